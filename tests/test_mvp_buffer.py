"""MVP's vertical detection buffer (``MVPConfig.detect_buffer_z_m``, the ``*_vbuf`` rules):
detection against a plain loop, a pair exactly H_C2 apart, the named rules and bad settings."""

from __future__ import annotations

import pytest
from test_baselines import HEAD_ON, ac, scenario
from test_mvp_hold import _poisson_sim
from test_surveillance_rules import _loop_conflict

from marl_atc.baselines import make_policy
from marl_atc.baselines.mvp import MVPConfig, detect_conflicts, velocities
from marl_atc.baselines.registry import VBUF_Z_M


@pytest.mark.parametrize("buffer_z_m", [0.0, 100.0, VBUF_Z_M])
def test_buffered_detection_matches_a_plain_loop(buffer_z_m):
    """Every present pair i < j: the intrusion intervals of the straight-line relative motion
    into the box of radius R_C2 and half-height H_C2 + buffer."""
    sim = _poisson_sim(steps=300, density=2.0)
    air = sim.config.airspace
    geo = detect_conflicts(sim, 300.0, buffer_z_m=buffer_z_m)
    got = {(int(b), int(i), int(j)): bool(c)
           for b, i, j, c in zip(geo.b, geo.i, geo.j, geo.conflict, strict=True)}
    vx, vy, vz = velocities(sim)
    want = {}
    for b in range(sim.n_airspaces):
        for i in range(sim.n_slots):
            for j in range(i + 1, sim.n_slots):
                if not (sim.present[b, i] and sim.present[b, j]):
                    continue
                d = (sim.x_m[b, j] - sim.x_m[b, i], sim.y_m[b, j] - sim.y_m[b, i],
                     sim.z_m[b, j] - sim.z_m[b, i])
                dv = (vx[b, j] - vx[b, i], vy[b, j] - vy[b, i], vz[b, j] - vz[b, i])
                want[(b, i, j)] = _loop_conflict(d, dv, air.c2_radius_m,
                                                 air.c2_half_height_m + buffer_z_m, 300.0)
    assert got == want and sum(want.values()) > 0


def test_the_buffer_adds_conflicts_on_the_altitude_grid():
    sim = _poisson_sim(steps=300, density=2.0)
    plain = detect_conflicts(sim, 300.0).conflict
    buffered = detect_conflicts(sim, 300.0, buffer_z_m=VBUF_Z_M).conflict
    assert not (plain & ~buffered).any() and (buffered & ~plain).any()


def test_a_head_on_pair_exactly_h_c2_apart():
    """The C2 box (strict |Δz| < H_C2) sees no conflict in a head-on pair 600 m apart; one
    altitude step toward the other would make it a loss of separation.  The buffered rules
    detect it and act; the plain ones fly nominally."""
    sim = scenario([HEAD_ON[0], ac(0, 50_000, 180, z=8600.0)])
    assert sim.config.airspace.c2_half_height_m == 600.0
    assert not detect_conflicts(sim).conflict.any()
    assert detect_conflicts(sim, buffer_z_m=1e-3).conflict.all()
    for name in ("mvp", "mvp_goalhold_inside"):
        plain, buffered = make_policy(name), make_policy(name + "_vbuf")
        for p in (plain, buffered):
            p.reset(sim, [0])
        assert not plain.act(sim)[0, :2].any()                 # nominal: no command
        assert buffered.act(sim)[0, :2].any() and buffered.last_in_conflict[0, :2].all()


def test_the_named_rules_carry_the_buffer_and_leave_the_callers_config():
    mine = MVPConfig(margin=1.2)
    for name, inside in (("mvp_vbuf", False), ("mvp_goalhold_inside_vbuf", True)):
        policy = make_policy(name, mvp=mine)
        assert policy.name == name
        assert policy.config.detect_buffer_z_m == VBUF_Z_M and policy.config.margin == 1.2
        assert policy.config.inside_only == inside
    assert mine.detect_buffer_z_m == 0.0 and make_policy("mvp").config.detect_buffer_z_m == 0.0


@pytest.mark.parametrize("value", [-1.0, float("nan"), float("inf")])
def test_bad_buffers_are_named(value):
    with pytest.raises(ValueError, match="detect_buffer_z_m"):
        MVPConfig(detect_buffer_z_m=value).validate()
