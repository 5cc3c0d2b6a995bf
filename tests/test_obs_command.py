"""The pending-command observation features (``ObsSpec.command``) against a plain loop, in the
ideal world and under the response option, where a command takes several steps."""

import math

import numpy as np
import pytest

from marl_atc.sim import BatchedAirspace, ObsSpec, SimConfig
from marl_atc.sim.observation import COMMAND_FEATURES, command_features


def loop_gaps(sim, b, i):
    """(alt, speed, heading) command minus state of slot (b, i), normalised, one aircraft."""
    air, s = sim.config.airspace, sim.state
    spd_cmd = s.speed_cmd_mps[0, b, i] if s.speed_rows else s.speed_mps[b, i]
    dh = (s.heading_cmd_deg[b, i] - s.heading_deg[b, i] + 180.0) % 360.0 - 180.0
    if dh == -180.0:
        dh = 180.0
    return ((s.alt_cmd_m[b, i] - s.z_m[b, i]) / (air.alt_max_m - air.alt_min_m),
            (spd_cmd - s.speed_mps[b, i]) / (air.speed_max_mps - air.speed_min_mps),
            dh / 180.0)


@pytest.mark.parametrize("response", [False, True])
def test_command_gaps_against_a_loop_and_the_spec_layout(response):
    cfg = SimConfig()
    cfg.traffic.mode, cfg.traffic.density, cfg.traffic.duration_s = "poisson", 2.0, 1800.0
    if response:
        cfg.world.response_accel_mps2, cfg.world.response_climb_mps = 0.71, 7.6
        cfg.world.response_turn_dps = 1.13
    sim = BatchedAirspace(cfg, n_airspaces=3)
    sim.reset(seed=3)
    rng = np.random.default_rng(3)
    plain, spec = ObsSpec(n_intruders=2, exit_time=True), ObsSpec(n_intruders=2, exit_time=True,
                                                                   command=True)
    assert spec.dim == plain.dim + len(COMMAND_FEATURES)
    assert spec.feature_names[-3:] == COMMAND_FEATURES
    lo, hi = spec.bounds(cfg.airspace)
    nonzero = 0
    for _ in range(120):
        sim.step(np.where(rng.random((3, sim.n_slots)) < 0.3, rng.integers(0, 7, (3, sim.n_slots)),
                          0))
        got = command_features(sim, cfg.airspace)
        for b in range(3):
            for i in range(sim.n_slots):
                want = loop_gaps(sim, b, i) if sim.present[b, i] else (0.0, 0.0, 0.0)
                np.testing.assert_allclose(got[b, i], want, atol=1e-12)
                nonzero += any(abs(v) > 1e-9 for v in want)
        with_cmd, without = spec.compute(sim), plain.compute(sim)
        np.testing.assert_array_equal(with_cmd[..., :plain.dim], without)
        np.testing.assert_array_equal(with_cmd[..., plain.dim:], got.astype(np.float32))
        assert (with_cmd >= lo - 1e-6).all() and (with_cmd <= hi + 1e-6).all()
    # under the response rates commands stay pending for several steps
    assert (nonzero > 100) if response else True


def test_command_flag_round_trips_and_old_specs_are_unchanged():
    spec = ObsSpec(n_intruders=1, command=True)
    assert ObsSpec.from_dict(spec.to_dict()) == spec
    assert "command" not in ObsSpec(n_intruders=1).to_dict()
    assert math.isclose(ObsSpec(n_intruders=1).dim + 3, spec.dim)
