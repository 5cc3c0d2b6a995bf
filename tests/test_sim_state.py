"""SimState: named rows over the stacked buffers, growth, copies of airspaces, clearing, and the
simulator that shows the state's fields as its own."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from marl_atc.sim import BatchedAirspace, SimConfig
from marl_atc.sim.layout import BOOL_SLOTS, FLOAT_SLOTS, INT_SLOTS, INT_START, PAIR_SLOTS
from marl_atc.sim.state import BUFFER_SLOTS, Row, SimState


def _busy_state(seed: int = 0, b: int = 3, steps: int = 30) -> BatchedAirspace:
    sim = BatchedAirspace(SimConfig(), n_airspaces=b)
    sim.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        sim.step((rng.random(sim.action_mask().shape) * sim.action_mask()).argmax(-1))
    return sim


def test_every_slot_name_is_a_row_of_its_buffer():
    for buffer, names in (("fbuf", FLOAT_SLOTS), ("ibuf", INT_SLOTS), ("bbuf", BOOL_SLOTS),
                          ("pbuf", PAIR_SLOTS)):
        assert BUFFER_SLOTS[buffer] == names
        for k, name in enumerate(names):
            row = vars(SimState)[name]
            assert isinstance(row, Row) and (row.buffer, row.index) == (buffer, k)
    sim = _busy_state()
    s = sim.state
    for k, name in enumerate(FLOAT_SLOTS):
        view = getattr(s, name)
        assert view.base is s.fbuf and np.shares_memory(view, s.fbuf[k])
    # assigning through a row writes into the buffer (one memory), in place
    before = s.fbuf
    s.speed_mps = np.full(s.speed_mps.shape, 123.0)
    assert s.fbuf is before and np.all(s.fbuf[FLOAT_SLOTS.index("speed_mps")] == 123.0)


def test_empty_state_matches_the_layout_defaults():
    s = SimState.empty(2, 5)
    assert (s.n_airspaces, s.n_slots) == (2, 5)
    for name, start in INT_START.items():
        assert np.all(getattr(s, name) == start), name
    assert not s.present.any() and s.done.all() and np.all(np.isinf(s.queue_next_time_s))
    assert len(s.rngs) == len(s.queues) == 2


def test_grown_pads_every_array_like_a_slot_by_slot_copy():
    s = _busy_state().state
    m_old = s.n_slots
    old = {f.name: np.copy(getattr(s, f.name)) for f in dataclasses.fields(s)
           if isinstance(getattr(s, f.name), np.ndarray)}
    near = s.pair_state.near.copy()
    s = s.grown(m_old + 3)
    empty = SimState.empty(s.n_airspaces, m_old + 3)
    for name, before in old.items():
        after, blank = getattr(s, name), getattr(empty, name)
        assert after.shape[:-1] == blank.shape[:-1] or name in ("in_c1", "in_c2", "pbuf")
        for idx in np.ndindex(after.shape):
            slot_axes = idx[-2:] if name in ("in_c1", "in_c2", "pbuf") else idx[-1:]
            if name in ("step_count", "n_spawned", "n_exited", "n_crashed", "crash_events",
                        "los_events", "los_pairs", "predicted_pairs", "done",
                        "queue_remaining", "queue_next_time_s", "spawn_step"):
                assert after[idx] == before[idx]
            elif all(i < m_old for i in slot_axes):
                assert after[idx] == before[idx], (name, idx)
            else:
                assert after[idx] == blank[idx], (name, idx)
    np.testing.assert_array_equal(s.pair_state.near[:, :m_old], near)
    assert np.all(np.isinf(s.pair_state.near[:, m_old:]))


def test_take_copies_the_chosen_airspaces_and_starts_the_rest_afresh():
    sim = _busy_state(seed=1)
    s = sim.state
    index = np.array([2, 0, 2])
    rngs = [np.random.default_rng(k) for k in range(3)]
    out = s.take(index, rngs)
    for name in ("fbuf", "ibuf", "bbuf", "pbuf"):
        for k, b in enumerate(index):
            np.testing.assert_array_equal(getattr(out, name)[:, k], getattr(s, name)[:, b])
    for name in ("controllable", "any_c1", "in_c1", "in_c2", "step_count", "n_spawned", "done"):
        for k, b in enumerate(index):
            np.testing.assert_array_equal(getattr(out, name)[k], getattr(s, name)[b])
    assert not out.freed.any() and not out.los_events.any() and not out.queue_remaining.any()
    assert out.rngs == rngs and all(out.log.finished(k).size == 0 for k in range(3))
    # reusing ``out`` gives the same state
    again = s.take(index, rngs, out=out)
    assert again is out
    np.testing.assert_array_equal(again.fbuf, s.fbuf[:, index])


def test_clear_empties_only_the_masked_airspaces():
    sim = _busy_state(seed=2)
    s = sim.state
    keep = s.fbuf[:, 1].copy(), s.ibuf[:, 1].copy(), s.los_events[1]
    s.clear(np.array([True, False, True]))
    blank = SimState.empty(1, s.n_slots)
    for b in (0, 2):
        np.testing.assert_array_equal(s.ibuf[:, b], blank.ibuf[:, 0])
        assert not s.fbuf[:, b].any() and not s.present[b].any() and s.step_count[b] == 0
    np.testing.assert_array_equal(s.fbuf[:, 1], keep[0])
    np.testing.assert_array_equal(s.ibuf[:, 1], keep[1])
    assert s.los_events[1] == keep[2]


def test_the_simulator_shows_its_state_fields():
    sim = _busy_state(seed=3)
    assert sim.x_m.base is sim.state.fbuf
    assert sim.n_slots == sim.state.n_slots and sim.step_count is sim.state.step_count
    # a field is written through the state, never shadowed by an attribute of the simulator
    with pytest.raises(AttributeError, match=r"sim\.state\.freed"):
        sim.freed = np.zeros_like(sim.freed)
    sim.state.present &= False
    assert not sim.present.any()
    with pytest.raises(AttributeError, match="no attribute 'x_mps'"):
        _ = sim.x_mps


def test_no_state_plumbing_in_the_simulation_core():
    # the state is SimState's fields, not attributes bound by name or a pickled __dict__
    sim_dir = Path(__file__).resolve().parents[1] / "marl_atc" / "sim"
    pattern = re.compile(r"__getstate__|setattr\(self")
    hits = [f"{p.name}:{i}" for p in sorted(sim_dir.rglob("*.py"))
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert hits == []
