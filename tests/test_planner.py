"""The fork of the core and the look-ahead planner, against slow references (one airspace at a
time, plain loops)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from marl_atc.baselines import NoopPolicy, make_policy
from marl_atc.baselines.planner import PlannerConfig, PlannerPolicy, rollout
from marl_atc.baselines.registry import make_planner
from marl_atc.evaluation.protocol import day_config, fly
from marl_atc.sim.config import SimConfig
from marl_atc.sim.core import BatchedAirspace
from marl_atc.sim.snapshot import snapshot

# a head-on pair and a crossing pair (at other levels), all entering at t = 0
ENCOUNTER = [
    dict(x_m=-30e3, y_m=0, z_m=8000, heading_deg=90, speed_mps=230, desired_alt_m=8000,
         desired_speed_mps=230, desired_heading_deg=90),
    dict(x_m=30e3, y_m=0, z_m=8000, heading_deg=270, speed_mps=230, desired_alt_m=8000,
         desired_speed_mps=230, desired_heading_deg=270),
    dict(x_m=0, y_m=-40e3, z_m=7000, heading_deg=0, speed_mps=240, desired_alt_m=7000,
         desired_speed_mps=240, desired_heading_deg=10),
    dict(x_m=-40e3, y_m=40e3, z_m=7000, heading_deg=135, speed_mps=220, desired_alt_m=7200,
         desired_speed_mps=225, desired_heading_deg=135),
]


def scenario_sim(n: int = 1, items=ENCOUNTER) -> BatchedAirspace:
    cfg = SimConfig()
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = items
    cfg.traffic.step_limit = 200
    sim = BatchedAirspace(cfg, n)
    sim.reset(seed=3)
    return sim


def state_of(sim: BatchedAirspace, k: int) -> tuple:
    return (sim.x_m[k].copy(), sim.y_m[k].copy(), sim.z_m[k].copy(),
            sim.heading_deg[k].copy(), sim.speed_mps[k].copy(), sim.present[k].copy(),
            sim.n_conflicts[k].copy())


def test_fork_steps_like_its_source_without_newcomers():
    src = scenario_sim(2)
    rng = np.random.default_rng(0)
    for _ in range(5):
        src.step(rng.integers(0, 7, (2, src.n_slots)))
    index = [1, 0, 1]
    fork = src.fork(index)
    assert fork.n_airspaces == 3 and fork.los_events.sum() == 0
    # the fork draws from generators of its own; given the source's, it must fly identically
    # (who loses control in a new conflict comes from them)
    fork.state.rngs = [copy.deepcopy(src.rngs[b]) for b in index]
    for _ in range(60):
        a = rng.integers(0, 7, (2, src.n_slots))
        src.step(a)
        fork.step(a[index])
        for k, b in enumerate(index):
            for x, y in zip(state_of(fork, k), state_of(src, b), strict=True):
                np.testing.assert_array_equal(x, y)


def test_fork_of_a_day_spawns_nobody_and_leaves_its_source_alone():
    cfg = day_config(2.0, 3600.0)
    src = BatchedAirspace(cfg, 2)
    src.reset(seeds=[1000, 1001])
    for _ in range(200):
        src.step(np.zeros((2, src.n_slots), np.int64))
    before = snapshot(src)
    fork = src.fork([0, 1])
    spawned0 = fork.n_spawned.copy()
    for _ in range(120):
        fork.step(np.zeros((2, fork.n_slots), np.int64))
    np.testing.assert_array_equal(fork.n_spawned, spawned0)
    after = snapshot(src)
    assert repr(before) == repr(after)
    # under no action an aircraft's flight depends on nobody else: the fork's survivors fly
    # exactly as they do in the source
    for _ in range(120):
        src.step(np.zeros((2, src.n_slots), np.int64))
    for b in range(2):
        for i in np.flatnonzero(fork.present[b]):
            j = np.flatnonzero(src.agent_id[b] == fork.agent_id[b, i])
            assert j.size == 1
            assert src.x_m[b, j[0]] == fork.x_m[b, i] and src.z_m[b, j[0]] == fork.z_m[b, i]


def test_fork_rejects_another_airspace():
    src = scenario_sim()
    other = copy.deepcopy(src.config)
    other.airspace.c2_radius_m = 9000.0
    with pytest.raises(ValueError, match="same airspace"):
        src.fork([0], config=other)


def reference_score(sim: BatchedAirspace, b: int, base, n_steps: int, cfg: PlannerConfig,
                    over: dict[int, tuple[int, int]]) -> float:
    """The rollout score of airspace ``b`` flown alone, aircraft by aircraft in plain loops
    (``over``: slot → (action, steps))."""
    fork = sim.fork([b], seed=cfg.seed)
    ids0 = {int(i): int(fork.agent_id[0, i]) for i in np.flatnonzero(fork.present[0])}
    nact0 = fork.n_actions[0].copy()
    for t in range(n_steps):
        if fork.done.all():
            break
        a = base.act(fork, None)
        for slot, (action, steps) in over.items():
            if t < steps:
                a[0, slot] = action
        fork.step(a)
    air = sim.config.airspace
    score = cfg.w_los * fork.los_events[0] + cfg.w_crash * fork.crash_events[0]
    for i in ids0:
        crashed = fork.crash_with[0, i] >= 0
        if crashed:
            continue
        dz = abs(fork.desired_alt_m[0, i] - fork.z_m[0, i])
        ds = abs(fork.desired_speed_mps[0, i] - fork.speed_mps[0, i])
        dh = abs((fork.desired_heading_deg[0, i] - fork.heading_deg[0, i] + 180) % 360 - 180)
        score += cfg.w_goal * (dz / air.alt_step_m + ds / air.speed_step_mps
                               + dh / air.heading_step_deg)
        if not fork.present[0, i]:
            at_goal = dz < air.goal_alt_tol_m and ds < air.goal_speed_tol_mps \
                and dh < air.goal_heading_tol_deg
            score += cfg.w_bad_exit * (not at_goal)
        score += cfg.w_maneuver * (fork.n_actions[0, i] - nact0[i])
    return float(score)


def test_rollout_score_matches_the_loop_reference():
    sim = scenario_sim(2)
    cfg = PlannerConfig(w_goal=0.05, w_maneuver=0.01)
    base = make_policy("mvp_goalhold_inside")
    m = sim.n_slots
    over = np.full((3, m), -1)
    steps = np.zeros((3, m), np.int64)
    over[1, 0], steps[1, 0] = 1, 6
    over[2, 2], steps[2, 2] = 5, 2
    over[2, 1], steps[2, 1] = 2, 3
    res, _ = rollout(sim, np.array([0, 1, 1]), base, 30, cfg, over, steps)
    refs = [reference_score(sim, 0, base, 30, cfg, {}),
            reference_score(sim, 1, base, 30, cfg, {0: (1, 6)}),
            reference_score(sim, 1, base, 30, cfg, {2: (5, 2), 1: (2, 3)})]
    np.testing.assert_allclose(res.score, refs, rtol=1e-12, atol=1e-12)


def threatened_slots(sim: BatchedAirspace, base, n_steps: int) -> list[int]:
    """Slots of airspace 0 that lose separation or crash within ``n_steps`` under ``base``."""
    fork = sim.fork([0])
    conf0 = fork.n_conflicts[0].copy()
    for _ in range(n_steps):
        fork.step(base.act(fork, None))
    return [int(i) for i in np.flatnonzero(sim.present[0])
            if fork.n_conflicts[0, i] > conf0[i] or fork.crash_with[0, i] >= 0]


def test_planner_picks_the_best_candidate_of_a_brute_force_search():
    # the base flies no action: the head-on pair loses separation within the horizon
    sim = scenario_sim()
    cfg = PlannerConfig(horizon_s=150.0, macro_steps=[2, 6], max_aircraft=4)
    planner = PlannerPolicy(cfg, NoopPolicy())
    planner.reset(sim, [0])
    chosen = planner.act(sim)
    n_steps = 30
    threatened = threatened_slots(sim, NoopPolicy(), n_steps)
    assert len(threatened) >= 2
    base_score = reference_score(sim, 0, NoopPolicy(), n_steps, cfg, {})
    best, best_key = base_score, None
    for slot in threatened:                               # equal LoS counts: slot order
        for action in range(1, 7):                        # 0 is the base's own action
            for n in (2, 6):
                s = reference_score(sim, 0, NoopPolicy(), n_steps, cfg, {slot: (action, n)})
                if s < best - 1e-9:
                    best, best_key = s, (slot, action)
    assert best_key is not None and best < base_score
    expected = np.zeros(sim.n_slots, np.int64)
    expected[best_key[0]] = best_key[1]
    np.testing.assert_array_equal(chosen[0], expected)
    assert planner.stats.candidates == len(threatened) * 6 * 2
    assert planner.stats.overridden == 1


def test_planner_beats_its_base_and_is_deterministic():
    cfg = SimConfig()
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = ENCOUNTER
    cfg.traffic.step_limit = 200
    noop_runs = fly(NoopPolicy(), cfg, [0], compute_nominal=False)
    plan_cfg = PlannerConfig(horizon_s=120.0, rounds=2)
    runs = [fly(PlannerPolicy(plan_cfg, NoopPolicy()), cfg, [0], compute_nominal=False)[0]
            for _ in range(2)]
    assert noop_runs[0].los_events >= 2
    assert runs[0].los_events < noop_runs[0].los_events and runs[0].crash_events == 0
    np.testing.assert_array_equal(runs[0].records, runs[1].records)


def test_planner_without_threats_is_its_base():
    lone = [ENCOUNTER[0], dict(ENCOUNTER[2], x_m=60e3, y_m=-60e3)]
    sim = scenario_sim(items=lone)
    base = make_policy("mvp_goalhold_inside")
    planner = make_planner(PlannerConfig(check_every=3))
    planner.reset(sim, [0])
    for _ in range(40):
        a = planner.act(sim)
        np.testing.assert_array_equal(a, base.act(sim))
        sim.step(a)
    assert planner.stats.candidates == 0 and planner.stats.checks < 40


@pytest.mark.parametrize("field,value", [("horizon_s", 0.0), ("macro_steps", [0]),
                                         ("max_aircraft", 0), ("w_los", float("nan")),
                                         ("rounds", 0)])
def test_bad_planner_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"planner.{field}"):
        PlannerConfig(**{field: value}).validate()


def test_planner_base_cannot_be_a_planner():
    with pytest.raises(ValueError, match="planner.base"):
        make_planner(PlannerConfig(base="planner"))


def test_a_run_plans_the_same_whatever_shares_its_batch():
    cfg = day_config(2.0, 1800.0)
    alone = fly(make_planner(), cfg, [1001], compute_nominal=False)[0]
    batch = fly(make_planner(), cfg, [1000, 1001, 1002], compute_nominal=False)[1]
    assert alone.los_events == batch.los_events
    np.testing.assert_array_equal(alone.records, batch.records)
