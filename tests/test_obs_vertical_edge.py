"""The vertical-edge observation features (``ObsSpec.vertical_edge``) against a plain loop, on
the truth and on a surveillance picture, and the spec's layout."""

import math

import numpy as np
import pytest
from test_surveillance_rules import _picture

from marl_atc.sim import BatchedAirspace, ObsSpec, SimConfig
from marl_atc.sim.observation import (
    EDGE_CLIP_STEPS,
    EDGE_FEATURES,
    observations,
    vertical_edge_features,
)


def loop_clearances(sim, b, i, picture=None):
    """(above, below) of slot (b, i), one intruder after the other."""
    air = sim.config.airspace
    best = [math.inf, math.inf]
    for j in range(sim.n_slots):
        if j == i or not sim.present[b, j]:
            continue
        e = np.zeros(3) if picture is None else picture.error[b, j, :3]
        if picture is not None and picture.dropped is not None and picture.dropped[b, i, j]:
            continue
        dx = sim.x_m[b, j] + e[0] - sim.x_m[b, i]
        dy = sim.y_m[b, j] + e[1] - sim.y_m[b, i]
        dz = sim.z_m[b, j] + e[2] - sim.z_m[b, i]
        if math.hypot(dx, dy) >= air.c2_radius_m:
            continue
        if dz >= 0:
            best[0] = min(best[0], (dz - air.c2_half_height_m) / air.alt_step_m)
        if dz <= 0:
            best[1] = min(best[1], (-dz - air.c2_half_height_m) / air.alt_step_m)
    return [min(max(v, 0.0), EDGE_CLIP_STEPS) / EDGE_CLIP_STEPS for v in best]


def _busy_sim():
    cfg = SimConfig()
    cfg.traffic.mode, cfg.traffic.density, cfg.traffic.duration_s = "poisson", 3.0, 3600.0
    sim = BatchedAirspace(cfg, n_airspaces=2)
    sim.reset(seed=4)
    rng = np.random.default_rng(4)
    for _ in range(300):
        sim.step(np.where(rng.random((2, sim.n_slots)) < 0.3,
                          rng.integers(0, 7, (2, sim.n_slots)), 0))
    return sim


@pytest.mark.parametrize("noisy", [False, True])
def test_clearances_against_a_loop(noisy):
    sim = _busy_sim()
    pic = _picture(sim) if noisy else None
    got = vertical_edge_features(sim, sim.config.airspace, pic)
    seen_edge = 0
    for b in range(sim.n_airspaces):
        for i in range(sim.n_slots):
            want = loop_clearances(sim, b, i, pic) if sim.present[b, i] else [0.0, 0.0]
            np.testing.assert_allclose(got[b, i], want, atol=1e-12)
            seen_edge += sim.present[b, i] and min(want) == 0.0
    assert seen_edge > 0                    # some aircraft sit at a C2 edge (or inside one)


def test_the_spec_appends_them_last_within_bounds():
    sim = _busy_sim()
    air = sim.config.airspace
    plain = ObsSpec(n_intruders=3, intruder_features="cpa_goal_body", summary=True,
                    exit_time=True)
    spec = ObsSpec(n_intruders=3, intruder_features="cpa_goal_body", summary=True,
                   exit_time=True, vertical_edge=True)
    assert spec.dim == plain.dim + len(EDGE_FEATURES)
    assert spec.feature_names[-2:] == EDGE_FEATURES
    with_edge, without = spec.compute(sim), plain.compute(sim)
    np.testing.assert_array_equal(with_edge[..., :plain.dim], without)
    np.testing.assert_array_equal(with_edge[..., plain.dim:],
                                  vertical_edge_features(sim, air).astype(np.float32))
    lo, hi = spec.bounds(air)
    assert (with_edge >= lo).all() and (with_edge <= hi).all()
    # after the pending commands when both are set
    both = observations(sim, air, 0, command=True, vertical_edge=True)
    np.testing.assert_array_equal(both[..., -2:], vertical_edge_features(sim, air)
                                  .astype(np.float32))


def test_flag_round_trips_and_old_specs_are_unchanged():
    spec = ObsSpec(n_intruders=1, vertical_edge=True)
    assert ObsSpec.from_dict(spec.to_dict()) == spec
    assert "vertical_edge" not in ObsSpec(n_intruders=1).to_dict()
    with pytest.raises(ValueError, match="vertical_edge"):
        ObsSpec(vertical_edge="yes")
