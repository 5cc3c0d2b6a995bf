"""The memoryless MVP (baselines/mvp_hold.py): hold rules against a plain-loop reference, the
policy is a function of the present state, and it resolves the canonical encounters."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_baselines import CROSSING, HEAD_ON, OBLIQUE, fly_until_done, scenario
from test_observation import reference_exit_time

from marl_atc.baselines import MVPHoldPolicy, MVPPolicy, NoopPolicy, make_policy
from marl_atc.baselines.mvp import MVPConfig, detect_conflicts, mvp_velocity_change
from marl_atc.baselines.mvp_hold import geometric_hold, goal_hold, goal_hold_in_sector
from marl_atc.sim import BatchedAirspace, SimConfig
from marl_atc.sim.core import OUTCOME_EXIT


def _poisson_sim(seed=3, steps=300, density=1.5, b=2):
    cfg = SimConfig()
    cfg.traffic.mode, cfg.traffic.density, cfg.traffic.duration_s = "poisson", density, 7200.0
    sim = BatchedAirspace(cfg, b)
    sim.reset(seeds=[seed + k for k in range(b)])
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        sim.step(rng.integers(0, 7, (b, sim.n_slots)) * (rng.random((b, sim.n_slots)) < 0.2))
    assert steps == 0 or sim.present.sum() > 10
    return sim


def _loop_cpa(dx, dy, dvx, dvy, lookahead_s):
    """Horizontal CPA of one pair, the obvious way: time clipped to [0, lookahead]."""
    vr2 = dvx * dvx + dvy * dvy
    t = 0.0 if vr2 == 0.0 else -(dx * dvx + dy * dvy) / vr2
    t = min(max(t, 0.0), lookahead_s)
    return t, math.hypot(dx + dvx * t, dy + dvy * t)


def _loop_holds(sim, radius_m, half_height_m, lookahead_s, rule):
    out = np.zeros(sim.present.shape, bool)
    for b in range(sim.n_airspaces):
        for i in range(sim.n_slots):
            if not sim.present[b, i]:
                continue
            for j in range(sim.n_slots):
                if j == i or not sim.present[b, j]:
                    continue
                hi, hj = math.radians(sim.heading_deg[b, i]), math.radians(sim.heading_deg[b, j])
                if rule != "horizontal":
                    hi = math.radians(sim.desired_heading_deg[b, i])
                    si = sim.desired_speed_mps[b, i]
                else:
                    si = sim.speed_mps[b, i]
                sj = sim.speed_mps[b, j]
                dx, dy = sim.x_m[b, j] - sim.x_m[b, i], sim.y_m[b, j] - sim.y_m[b, i]
                dvx = sj * math.sin(hj) - si * math.sin(hi)
                dvy = sj * math.cos(hj) - si * math.cos(hi)
                t, miss = _loop_cpa(dx, dy, dvx, dvy, lookahead_s)
                if rule != "horizontal":
                    z_j = sim.z_m[b, j] + sim.vz_mps[b, j] * t
                    hit = miss < radius_m and abs(z_j - sim.desired_alt_m[b, i]) < half_height_m
                    if rule == "goal_exit":
                        # the own aircraft, flying its goal, is still inside the sector at the CPA
                        x_t = sim.x_m[b, i] + si * math.sin(hi) * t
                        y_t = sim.y_m[b, i] + si * math.cos(hi) * t
                        hit &= math.hypot(x_t, y_t) < sim.config.airspace.radius_m
                else:
                    hit = t > 0.0 and miss < radius_m
                out[b, i] |= hit
    return out


@pytest.mark.parametrize("rule", ["horizontal", "goal", "goal_exit"])
def test_hold_rules_match_a_plain_loop(rule):
    sim = _poisson_sim()
    scale = 1.5 * 1.05
    air = sim.config.airspace
    rule_fn = {"horizontal": geometric_hold, "goal": goal_hold,
               "goal_exit": goal_hold_in_sector}[rule]
    # a long lookahead, so that some goal CPAs fall beyond the own exit
    lookahead_s = 900.0 if rule == "goal_exit" else 300.0
    fast = rule_fn(sim, scale, lookahead_s)
    slow = _loop_holds(sim, scale * air.c2_radius_m, scale * air.c2_half_height_m, lookahead_s,
                       rule)
    np.testing.assert_array_equal(fast, slow)
    assert slow.any() and not slow.all()
    if rule == "goal_exit":
        # the exit condition removes holds, and only removes them
        everywhere = goal_hold(sim, scale, lookahead_s)
        assert (slow <= everywhere).all() and (everywhere & ~slow).any()
    with pytest.raises(ValueError, match="hold radius"):
        rule_fn(sim, 4.0, 300.0)


@pytest.mark.parametrize("name", ["mvp_hold", "mvp_goalhold", "mvp_goalhold_exit"])
def test_memoryless_mvp_is_a_function_of_the_present_state(name):
    """The same state gives the same actions to a fresh policy and one with a history; MVP
    itself does not (its in-resolution memory)."""
    sim = _poisson_sim(steps=0)
    flown = make_policy(name)
    flown.reset(sim)
    for _ in range(400):
        sim.step(flown.act(sim))
    fresh = make_policy(name)
    fresh.reset(sim)
    np.testing.assert_array_equal(flown.act(sim), fresh.act(sim))


def test_memoryless_mvp_takes_mvp_actions_in_conflict():
    sim = _poisson_sim(steps=400)
    mvp, hold = MVPPolicy(), MVPHoldPolicy()
    mvp.reset(sim)
    a_mvp, a_hold = mvp.act(sim), hold.act(sim)
    conflict = mvp.last_in_conflict & sim.controllable
    assert conflict.any()
    np.testing.assert_array_equal(a_mvp[conflict], a_hold[conflict])
    assert (a_hold[hold.last_holding & ~conflict & sim.controllable] == 0).all()


@pytest.mark.parametrize("name", ["mvp_hold", "mvp_goalhold", "mvp_goalhold_exit"])
@pytest.mark.parametrize("items", [HEAD_ON, CROSSING, OBLIQUE],
                         ids=["head_on", "crossing", "oblique"])
def test_memoryless_mvp_resolves_canonical_encounters(name, items):
    assert fly_until_done(scenario(items), NoopPolicy()).crash_events[0] == 1
    sim = fly_until_done(scenario(items), make_policy(name))
    assert sim.crash_events[0] == 0 and sim.los_events[0] == 0
    rec = sim.finished_records(0)
    assert (rec["outcome"] == OUTCOME_EXIT).all()
    assert rec["correct_exit"].all()


def test_bad_hold_settings_are_named():
    with pytest.raises(ValueError, match="hold_factor"):
        MVPHoldPolicy(hold_factor=float("nan"))
    with pytest.raises(ValueError, match="hold rule"):
        MVPHoldPolicy(rule="sideways")
    assert MVPHoldPolicy(hold_factor=2.0, rule="goal").name == "mvp_goalhold_f2"


@pytest.mark.parametrize("tie_break", ["slot", "position"])
def test_level_pair_tie_break(tie_break):
    """A level head-on pair: MVP picks who climbs by slot index, the memoryless teachers'
    ``tie_break="position"`` by position, so listing the aircraft the other way round swaps
    their velocity changes with them."""
    pair = [HEAD_ON[0], dict(HEAD_ON[1], x_m=2_000.0)]   # off-axis: the eastern one climbs
    cfg = MVPConfig(tie_break=tie_break)
    dvz = []
    for items in (pair, pair[::-1]):
        sim = scenario(items)
        geo = detect_conflicts(sim)
        assert geo.conflict.any()
        dvz.append(mvp_velocity_change(sim, geo, cfg)[0, :2, 2])
    if tie_break == "position":
        np.testing.assert_array_equal(dvz[0], dvz[1][::-1])
        assert dvz[0][1] > 0 > dvz[0][0]                # the eastern aircraft climbs
    else:
        np.testing.assert_array_equal(dvz[0], dvz[1])   # slot 0 descends whoever it is
        assert dvz[0][0] < 0 < dvz[0][1]
    assert MVPHoldPolicy(cfg).config.tie_break == "position"
    assert cfg.tie_break == tie_break                   # the caller's config is not changed


def test_inside_only_detection_matches_a_plain_loop():
    """MVPConfig.inside_only drops exactly the conflicts whose loss of separation would begin
    after one of the pair, flying straight on, has left the circle."""
    sim = _poisson_sim(steps=400, density=2.0)
    radius, horizon_s = sim.config.airspace.radius_m, 1e5
    # a long lookahead, so that some predicted conflicts begin beyond an exit
    plain = detect_conflicts(sim, 3000.0)
    inside = detect_conflicts(sim, 3000.0, inside_only=True)
    np.testing.assert_array_equal(inside.tlos, plain.tlos)
    expected = plain.conflict.copy()
    for k in np.flatnonzero(plain.conflict):
        exits = []
        for m in (plain.i[k], plain.j[k]):
            b = plain.b[k]
            s_h = math.sqrt(sim.speed_mps[b, m] ** 2 - sim.vz_mps[b, m] ** 2)
            # the observation test's bisection reference, with a horizon no flight reaches
            exits.append(horizon_s * reference_exit_time(
                sim.x_m[b, m], sim.y_m[b, m], s_h, sim.heading_deg[b, m], radius, horizon_s))
        expected[k] = plain.tlos[k] < min(exits)
    np.testing.assert_array_equal(inside.conflict, expected)
    assert expected.any() and (plain.conflict & ~expected).any()


def test_inside_only_policies_resolve_and_are_named():
    for name in ("mvp_inside", "mvp_goalhold_inside"):
        policy = make_policy(name)
        assert policy.name == name and policy.config.inside_only
        sim = fly_until_done(scenario(HEAD_ON), policy)
        assert sim.crash_events[0] == 0 and sim.los_events[0] == 0
    # the evaluation's shared MVP settings are copied, not changed
    shared = MVPConfig()
    make_policy("mvp_inside", mvp=shared)
    assert not shared.inside_only and make_policy("mvp", mvp=shared).name == "mvp"
