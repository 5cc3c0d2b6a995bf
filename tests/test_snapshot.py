"""A simulator restored from its plain-data snapshot steps exactly like the original."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from marl_atc.sim import BatchedAirspace, SimConfig
from marl_atc.sim.pairs import PairState
from marl_atc.sim.snapshot import restore, snapshot
from marl_atc.sim.state import FORMAT_VERSION, SimState


def _config(mode: str) -> SimConfig:
    cfg = SimConfig()
    cfg.traffic.mode = mode
    if mode == "poisson":
        cfg.traffic.duration_s = 1200.0
        cfg.traffic.density = 2.0
    else:
        cfg.traffic.step_limit = 25      # episodes end (and airspaces reset) within the test
    return cfg


def _run(sim: BatchedAirspace, rng: np.random.Generator, steps: int) -> list[np.ndarray]:
    """Step with random valid actions, resetting finished airspaces; returns what it saw."""
    seen = []
    for _ in range(steps):
        mask = sim.action_mask()
        actions = (rng.random(mask.shape) * mask).argmax(-1)
        res = sim.step(actions)
        seen += [res.goal, res.terminated, sim.x_m.copy(), sim.present.copy()]
        if sim.done.any():
            seen.append(sim.reset(mask=sim.done))
    return seen


def _plain_leaves(tree) -> set[type]:
    """The types of the leaves of a snapshot (dicts and lists walked)."""
    if isinstance(tree, dict):
        return set().union(*(_plain_leaves(v) for v in tree.values()))
    if isinstance(tree, list):
        return set().union(set(), *(_plain_leaves(v) for v in tree))
    return {type(tree)}


def _state_arrays(sim: BatchedAirspace) -> dict[str, np.ndarray]:
    state = sim.state
    return {f.name: getattr(state, f.name) for f in dataclasses.fields(state)
            if isinstance(getattr(state, f.name), np.ndarray)}


@pytest.mark.parametrize("mode", ["training", "poisson"])
def test_restored_simulator_steps_like_the_original(mode):
    sim = BatchedAirspace(_config(mode), n_airspaces=3)
    sim.reset(seed=5)
    _run(sim, np.random.default_rng(0), 30)          # mid-episode, after some resets
    snap = snapshot(sim)
    # plain data only (a checkpoint loads it with weights_only=True once arrays are tensors)
    assert _plain_leaves(snap) <= {type(None), bool, int, float, str, np.ndarray}
    copy = BatchedAirspace(_config(mode), n_airspaces=3)
    copy.reset(seed=99)                               # a different state, overwritten
    restore(copy, snap)
    a = _run(sim, np.random.default_rng(1), 40)
    b = _run(copy, np.random.default_rng(1), 40)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    for name, value in _state_arrays(sim).items():
        np.testing.assert_array_equal(value, _state_arrays(copy)[name], err_msg=name)
    for b_ in range(3):
        np.testing.assert_array_equal(sim.finished_records(b_), copy.finished_records(b_))
    # the snapshot shares no array with sim: stepping sim leaves it as it was
    frozen = pickle.dumps(snap)
    _run(sim, np.random.default_rng(2), 5)
    assert pickle.dumps(snap) == frozen

def test_snapshot_lists_simstate_fields_with_a_format_version():
    sim = BatchedAirspace(SimConfig(), n_airspaces=2)
    sim.reset(seed=0)
    snap = snapshot(sim)
    assert snap["format"] == FORMAT_VERSION
    assert list(snap["fields"]) == [f.name for f in dataclasses.fields(SimState)]
    # no cache is stored: the pair state keeps its neighbour list, not its dense views
    pair = snap["fields"]["pair_state"]["fields"]
    assert not set(pair) & set(PairState.CACHES)


def test_restore_refuses_another_batch_format_fields_and_foreign_classes():
    sim = BatchedAirspace(SimConfig(), n_airspaces=2)
    sim.reset(seed=0)
    snap = snapshot(sim)
    with pytest.raises(ValueError, match="airspaces"):
        restore(BatchedAirspace(SimConfig(), n_airspaces=3), snap)
    # format 1: the raw attribute dict of the simulator before SimState
    old = {"n_airspaces": 2, "state": {"kind": "dict", "id": 0, "items": []}}
    with pytest.raises(ValueError, match=f"format 1.*reads format {FORMAT_VERSION}"):
        restore(sim, old)
    with pytest.raises(ValueError, match="format 7"):
        restore(sim, {**snap, "format": 7})
    short = {**snap, "fields": {k: v for k, v in snap["fields"].items() if k != "rngs"}}
    with pytest.raises(ValueError, match=r"missing \['rngs'\]"):
        restore(sim, short)
    forged = {**snap, "fields": {**snap["fields"],
                                 "log": {"kind": "object", "id": 999, "class": "system",
                                         "fields": {}}}}
    with pytest.raises(ValueError, match="may not hold a 'system'"):
        restore(sim, forged)
