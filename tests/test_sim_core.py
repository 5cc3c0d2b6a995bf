"""The batched simulation core: crashes, separation, uncontrollable rule, reward, adjacency,
traffic and batching (docs/model.md §2–5)."""

import math

import numpy as np
import pytest
from reference import loop_predicted_depth
from tasked import TaskedSim

from marl_atc.sim import OUTCOME_CRASH, BatchedAirspace, SimConfig
from marl_atc.sim.goal import goal_distance_steps
from marl_atc.task import RewardConfig


def ac(x, y, heading, z=8000.0, speed=230.0, t=0.0, des=None, pair=None):
    """A scenario aircraft; by default it already flies at its desired state."""
    d = {"t_s": t, "x_m": x, "y_m": y, "z_m": z, "heading_deg": heading, "speed_mps": speed,
         "desired_alt_m": z, "desired_speed_mps": speed, "desired_heading_deg": heading}
    d.update(des or {})
    if pair is not None:
        d["pair"] = pair
    return d


def scenario_sim(aircraft, reward=None, **sim_kw):
    """One airspace of ``aircraft`` under the task of ``reward`` (default the paper's)."""
    cfg = SimConfig(**sim_kw)
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = aircraft
    sim = TaskedSim(BatchedAirspace(cfg, n_airspaces=1), reward)
    sim.reset(seed=0)
    return sim


def noop(sim):
    return np.zeros((sim.n_airspaces, sim.n_slots), np.int64)


# --------------------------------------------------------------------------- crashes
@pytest.mark.parametrize("tick_s", [0.1, 0.5])
@pytest.mark.parametrize("miss_m, crash", [(50.0, True), (99.0, True), (101.0, False),
                                           (150.0, False)])
def test_head_on_pass_between_samples(miss_m, crash, tick_s):
    """Head-on at 2×240 m/s with closest approach at t = 2.25 s, between sample instants: the
    segment CPA must see it even when sub-sampling at 0.5 s."""
    v = 240.0
    gap = 2 * v * 2.25
    sim = scenario_sim([ac(-gap / 2, 0.0, 90.0, speed=v), ac(gap / 2, miss_m, 270.0, speed=v)])
    sim.config.airspace.tick_s = tick_s
    res = sim.step(noop(sim))
    assert bool(res.crashed[0, :2].all()) == crash
    if crash:
        assert sim.crash_events[0] == 1 and not sim.present[0].any()


def test_sampled_distance_alone_misses_that_crash():
    """Sanity check of the test above: at the 0.5 s instants the two are > 100 m apart."""
    v, miss = 240.0, 50.0
    gap = 2 * v * 2.25
    samples = np.arange(0, 5.01, 0.5)
    assert np.hypot(gap - 2 * v * samples, miss).min() > 100.0


def test_crash_reward_is_minus_100_both_terminated():
    sim = scenario_sim([ac(-600.0, 0.0, 90.0), ac(600.0, 0.0, 270.0)])
    # they start inside each other's C2: one of them is already uncontrollable (Φ = 0)
    phi_before = np.where(sim.controllable[0, :2], 1200.0 / 10_000.0 - 1.0, 0.0)
    assert np.allclose(sim.phi[0, :2], phi_before)
    res = sim.step(noop(sim))
    assert res.terminated[0, :2].all() and res.crashed[0, :2].all()
    # Φ(s') = 0 after a crash: r = -100 - Φ(s), also for the uncontrollable one
    assert np.allclose(res.reward[0, :2], -100.0 - phi_before)
    rec = sim.finished_records(0)
    assert (rec["outcome"] == OUTCOME_CRASH).all()
    assert sorted(rec["crash_with"]) == [0, 1]


# --------------------------------------------------------------------------- no-action traffic
def test_no_action_policy_makes_pairs_collide():
    """model.md §4: with no action every pair collides unless a member crashed into another."""
    sim = BatchedAirspace(SimConfig(), n_airspaces=16)
    sim.reset(seed=3)
    while not sim.done.all():
        sim.step(noop(sim))
    pairs = partner_hits = 0
    for b in range(16):
        rec = sim.finished_records(b)
        by_id = {int(r["agent_id"]): r for r in rec}
        for r in rec[::1]:
            if r["agent_id"] % 2:
                continue
            pairs += 1
            mate = by_id[int(r["agent_id"]) + 1]
            assert mate["pair_id"] == r["pair_id"]
            if r["crash_with"] == mate["agent_id"]:
                partner_hits += 1
            elif r["outcome"] == OUTCOME_CRASH or mate["outcome"] == OUTCOME_CRASH:
                partner_hits += 1  # one crashed into a third aircraft first
    assert pairs == 16 * 15
    assert partner_hits / pairs >= 0.99


# --------------------------------------------------------------------------- separation
def test_adjacency_on_hand_placed_aircraft():
    #   0 —(5 km)— 1 : C2; 0 —(20 km)— 2 : C1 only; 3 is 20 km away but 1500 m higher: none
    sim = scenario_sim([ac(0, 0, 0), ac(5000, 0, 0), ac(0, 20_000, 0),
                        ac(0, -20_000, 0, z=9500.0)])
    a_all, a_c1, a_c2 = (a[0, :4, :4] for a in sim.adjacency())
    expect_all = ~np.eye(4, dtype=bool)
    expect_c1 = np.zeros((4, 4), bool)
    for i, j in [(0, 1), (0, 2), (1, 2)]:
        expect_c1[i, j] = expect_c1[j, i] = True
    expect_c2 = np.zeros((4, 4), bool)
    expect_c2[0, 1] = expect_c2[1, 0] = True
    # plain-loop reference
    ref_c1 = np.zeros((4, 4), bool)
    for i in range(4):
        for j in range(4):
            if i != j:
                h = math.hypot(sim.x_m[0, i] - sim.x_m[0, j], sim.y_m[0, i] - sim.y_m[0, j])
                ref_c1[i, j] = h < 30_000 and abs(sim.z_m[0, i] - sim.z_m[0, j]) < 1200
    assert (a_all == expect_all).all() and (a_c1 == expect_c1).all() and (a_c1 == ref_c1).all()
    assert (a_c2 == expect_c2).all()
    assert not a_all[0, 4:].any() if sim.n_slots > 4 else True


def test_uncontrollable_rule():
    """Entering C2: a conflict is counted, one of the two loses control (mask = only 0, actions
    ignored, reward 0) and regains it once the pair has left C2."""
    # parallel aircraft 12 km apart converging: 0 flies 5° right toward 1
    sim = scenario_sim([ac(0, 0, 0.0), ac(10_500, 0, 0.0)])
    acts = noop(sim)
    assert sim.controllable[0, :2].all()
    res = None
    for _ in range(1):
        res = sim.step(acts)
    # already inside C2 after reset (10.5 km? no: 10.5 km > 10 km) -> move them in
    assert not sim.in_c2[0, 0, 1]
    sim2 = scenario_sim([ac(0, 0, 5.0), ac(10_200, 0, 355.0)])
    res = sim2.step(noop(sim2))
    assert sim2.in_c2[0, 0, 1]
    assert sim2.los_events[0] == 1 and (sim2.n_conflicts[0, :2] == 1).all()
    ctrl = sim2.controllable[0, :2]
    assert ctrl.sum() == 1
    lost = int(np.flatnonzero(~ctrl)[0])
    mask = sim2.action_mask()[0, lost]
    assert mask[0] and not mask[1:].any()
    # the uncontrollable one ignores its action and gets reward 0
    acts = noop(sim2)
    acts[0, lost] = 1
    z_before = sim2.z_m[0, lost]
    res = sim2.step(acts)
    assert sim2.z_m[0, lost] == z_before and res.reward[0, lost] == 0.0
    assert sim2.n_actions[0, lost] == 0
    # the other climbs away: 3 climbs take it out of the 600 m half-height? use 7 climbs
    other = 1 - lost
    for _ in range(8):
        acts = noop(sim2)
        acts[0, other] = 1
        sim2.step(acts)
    assert not sim2.in_c2[0, 0, 1]
    assert sim2.controllable[0, :2].all()


def test_uncontrollable_permanent_option():
    sim = scenario_sim([ac(0, 0, 5.0), ac(10_200, 0, 355.0)])
    sim.config.airspace.uncontrollable_permanent = True
    sim.step(noop(sim))
    lost = int(np.flatnonzero(~sim.controllable[0, :2])[0])
    other = 1 - lost
    for _ in range(8):
        acts = noop(sim)
        acts[0, other] = 1
        sim.step(acts)
    assert not sim.in_c2[0, 0, 1] and not sim.controllable[0, lost]


# --------------------------------------------------------------------------- reward
def test_reward_goal_alone():
    """At its desired state and alone: R = +1, Φ = 0 both sides."""
    sim = scenario_sim([ac(0, 0, 0.0)])
    res = sim.step(noop(sim))
    assert res.reward[0, 0] == pytest.approx(1.0)


def test_reward_shaping_alone_off_goal():
    """One step toward the goal: R = 0, F = γΦ(s') − Φ(s) with Φ = −k·steps."""
    sim = scenario_sim([ac(0, 0, 0.0, des={"desired_alt_m": 8300.0, "desired_heading_deg": 10.0})])
    acts = noop(sim)
    acts[0, 0] = 1
    res = sim.step(acts)
    gamma, k = 0.99, 0.1
    expected = gamma * (-k * (2 + 2)) - (-k * (3 + 2))
    assert res.reward[0, 0] == pytest.approx(expected)
    assert goal_distance_steps(np.array(300.0), np.array(0.0), np.array(10.0),
                               sim.config.airspace) == pytest.approx(5.0)


def test_reward_penalty_in_c2_and_potential_eq9():
    """Both inside C2: R = −1 each (the uncontrollable one: 0) and Φ = b·(d/R_C2 − 1)."""
    sim = scenario_sim([ac(0, 0, 0.0), ac(6000, 0, 0.0)])
    assert sim.phi[0, 0] == pytest.approx(0.6 - 1.0) or not sim.controllable[0, 0]
    acts = noop(sim)
    res = sim.step(acts)
    for i in range(2):
        if res.was_controllable[0, i]:
            # distance stays 6 km (parallel): Φ(s) = Φ(s') = -0.4
            assert res.reward[0, i] == pytest.approx(-1.0 + 0.99 * -0.4 - -0.4)
        else:
            assert res.reward[0, i] == 0.0


def test_reward_c1_only_has_zero_potential():
    sim = scenario_sim([ac(0, 0, 0.0, des={"desired_heading_deg": 20.0}), ac(20_000, 0, 0.0)])
    assert sim.phi[0, 0] == 0.0
    res = sim.step(noop(sim))
    assert res.reward[0, 0] == pytest.approx(0.0)


def test_reward_c1_goal_potential_option():
    """``c1_potential="goal"``: a C1-only neighbour leaves Φ = −k·(goal distance) in place, and
    the core's inlined Φ equals ``reward.potential``."""
    from marl_atc.task.reward import potential

    sim = scenario_sim([ac(0, 0, 0.0, des={"desired_heading_deg": 20.0}), ac(20_000, 0, 0.0)],
                       reward=RewardConfig(c1_potential="goal"))
    assert sim.any_c1[0, 0]
    assert sim.phi[0, 0] == pytest.approx(-0.1 * 4)
    near = np.full((1, sim.n_slots), 2.0)
    ref = potential(np.array([[4.0, 0.0]]), near[:, :2], sim.any_c1[:, :2],
                    sim.controllable[:, :2], sim.reward_config)
    np.testing.assert_allclose(sim.phi[:, :2], ref)
    res = sim.step(noop(sim))
    # one step flown at the commanded (current) heading: no progress, so F = (γ − 1)·Φ
    assert res.reward[0, 0] == pytest.approx((0.99 - 1.0) * -0.4)
    with pytest.raises(ValueError, match="c1_potential"):
        RewardConfig(c1_potential="none").validate()


def test_reward_shaping_off():
    sim = scenario_sim([ac(0, 0, 0.0, des={"desired_alt_m": 8300.0})])
    sim.reward_config.shaping = False
    res = sim.step(noop(sim))
    assert res.reward[0, 0] == 0.0


# --------------------------------------------------------------------------- batching, seeding
def _trajectory(sim, steps, seed):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        acts = rng.integers(0, 7, size=(sim.n_airspaces, 64))[:, :sim.n_slots]
        res = sim.step(acts)
        out.append((sim.x_m.copy(), sim.z_m.copy(), res.reward.copy(), sim.present.copy()))
    return out


def test_batched_core_equals_single_airspaces():
    seeds = [10, 11, 12]
    batch = TaskedSim(BatchedAirspace(SimConfig(), n_airspaces=3))
    batch.reset(seeds=seeds)
    singles = [TaskedSim(BatchedAirspace(SimConfig(), n_airspaces=1)) for _ in seeds]
    for s, sd in zip(singles, seeds, strict=True):
        s.reset(seeds=[sd])
    for _ in range(300):
        acts = np.zeros((3, batch.n_slots), np.int64)
        acts[:, ::3] = 6  # the same deterministic action pattern everywhere
        res = batch.step(acts)
        for b, s in enumerate(singles):
            r1 = s.step(np.zeros((1, s.n_slots), np.int64) + (np.arange(s.n_slots) % 3 == 0) * 6)
            m = min(s.n_slots, batch.n_slots)
            assert np.array_equal(batch.x_m[b, :m], s.x_m[0, :m])
            assert np.array_equal(res.reward[b, :m], r1.reward[0, :m])
            assert np.array_equal(batch.present[b, :m], s.present[0, :m])


def test_same_seed_same_trajectory_other_seed_differs():
    def run(seed):
        sim = TaskedSim(BatchedAirspace(SimConfig(), n_airspaces=2))
        sim.reset(seed=seed)
        return _trajectory(sim, 500, 0)

    a, b, c = run(5), run(5), run(6)
    assert all(np.array_equal(x, y)
               for ta, tb in zip(a, b, strict=True) for x, y in zip(ta, tb, strict=True))
    assert not all(np.array_equal(ta[0], tc[0]) for ta, tc in zip(a, c, strict=True))


def test_partial_reset_leaves_others_untouched():
    sim = BatchedAirspace(SimConfig(), n_airspaces=2)
    sim.reset(seed=1)
    for _ in range(10):
        sim.step(noop(sim))
    x1 = sim.x_m[1].copy()
    sim.reset(mask=np.array([True, False]))
    assert np.array_equal(sim.x_m[1], x1) and sim.step_count[0] == 0 and sim.step_count[1] == 10


def test_bad_actions_raise():
    sim = scenario_sim([ac(0, 0, 0.0)])
    for bad in (7, -1):
        acts = noop(sim)
        acts[0, 0] = bad
        with pytest.raises(ValueError, match="0–6"):
            sim.step(acts)
    acts = noop(sim).astype(float)
    acts[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        sim.step(acts)
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros((2, 2), np.int64))


@pytest.mark.parametrize("field, value", [("radius_m", -1.0), ("c2_radius_m", 0.0)])
def test_bad_airspace_config(field, value):
    cfg = SimConfig()
    setattr(cfg.airspace, field, value)
    with pytest.raises(ValueError, match=field):
        BatchedAirspace(cfg)


def test_negative_density_raises():
    cfg = SimConfig()
    cfg.traffic.density = -1.0
    with pytest.raises(ValueError, match="density"):
        BatchedAirspace(cfg)


def test_training_schedule():
    """≤ 10 at once, pairs enter together, creation stops after 30, step limit truncates."""
    cfg = SimConfig()
    cfg.traffic.step_limit = 400
    sim = BatchedAirspace(cfg, n_airspaces=4)
    sim.reset(seed=0)
    rng = np.random.default_rng(0)
    truncated_seen = False
    while not sim.done.all():
        res = sim.step(rng.integers(0, 7, size=(4, sim.n_slots)))
        assert (sim.present.sum(1) <= 10).all()
        assert (sim.n_spawned <= 30).all() and (sim.n_spawned % 2 == 0).all()
        truncated_seen |= bool(res.truncated.any())
        assert not (res.truncated & res.terminated).any()
    assert truncated_seen or (sim.n_spawned == 30).all()


def test_scenario_entry_times_and_yaml(tmp_path):
    import yaml

    items = [ac(0, 0, 0.0), ac(50_000, 0, 0.0, t=12.0)]
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({"aircraft": items}))
    sim = scenario_sim(str(path))
    assert sim.present[0].sum() == 1
    sim.step(noop(sim))
    sim.step(noop(sim))
    assert sim.present[0].sum() == 1
    sim.step(noop(sim))   # t = 15 s ≥ 12 s
    assert sim.present[0].sum() == 2


def test_scenario_bad_input():
    with pytest.raises(ValueError, match="missing field 'speed_mps'"):
        scenario_sim([{k: v for k, v in ac(0, 0, 0).items() if k != "speed_mps"}])
    with pytest.raises(ValueError, match="unknown field"):
        scenario_sim([{**ac(0, 0, 0), "speeed": 1}])
    with pytest.raises(FileNotFoundError):
        scenario_sim("/nonexistent/scenario.yaml")


def test_slots_grow_with_traffic():
    items = [ac(1000.0 * k, 0, 0.0, z=6000.0 + 100 * (k % 40)) for k in range(40)]
    sim = scenario_sim(items, initial_slots=4)
    assert sim.n_slots >= 40 and sim.present[0].sum() == 40
    sim.step(noop(sim))


def test_reset_with_own_done_array_as_mask():
    """``reset(mask=sim.done)`` must not be confused by reset() clearing ``done`` itself."""
    cfg = SimConfig()
    cfg.traffic.step_limit = 3
    sim = BatchedAirspace(cfg, n_airspaces=2)
    sim.reset(seed=0)
    for _ in range(3):
        sim.step(noop(sim))
    assert sim.done.all()
    sim.reset(mask=sim.done)
    assert (sim.present.sum(axis=1) == 10).all() and not sim.done.any()


def test_adjacency_arrays_are_not_live_views():
    sim = scenario_sim([ac(0, 0, 5.0), ac(10_200, 0, 355.0)])
    sim.step(noop(sim))
    _, _, c2 = sim.adjacency()
    kept = c2.copy()
    for _ in range(400):
        sim.step(noop(sim))
    assert np.array_equal(c2, kept)


def test_predicted_separation_potential_against_loop_and_in_reward():
    """Φ's predicted-separation term equals a per-pair loop; a head-on pair 60 km apart at the
    same level has the full −c; turning away pays through the shaping at once."""
    rew = RewardConfig(predicted_conflict_potential=2.0, predicted_margin=2.0)
    sim = scenario_sim([ac(0, 0, 90.0), ac(60_000, 0, 270.0), ac(0, 40_000, 180.0, z=9000.0)],
                       reward=rew)
    air = sim.config.airspace

    def loop_phi(i):
        return -2.0 * loop_predicted_depth(sim, 0, i, margin=2.0)

    def goal_phi(i):
        z, sp, h = (d[0, i] for d in sim.diffs())
        return -0.1 * float(goal_distance_steps(z, sp, h, air))

    # no aircraft has a C1 neighbour (30 km / 1200 m): Φ = goal term + separation term
    assert sim.phi[0, 0] == pytest.approx(-2.0)       # at its goal, head-on threat in full
    for i in range(3):
        assert sim.phi[0, i] == pytest.approx(goal_phi(i) + loop_phi(i), abs=1e-9)
    acts = noop(sim)
    acts[0, 0] = 6                                   # turn right, away from the head-on line
    res = sim.step(acts)
    assert not sim.any_c1[0, :3].any()
    for i in range(3):
        assert sim.phi[0, i] == pytest.approx(goal_phi(i) + loop_phi(i), abs=1e-9)
    assert loop_phi(0) > -2.0                        # the predicted miss widened
    assert res.reward[0, 0] == pytest.approx(0.99 * sim.phi[0, 0] - (-2.0), abs=1e-9)
    with pytest.raises(ValueError, match="predicted_conflict_potential"):
        RewardConfig(predicted_conflict_potential=-1.0).validate()


@pytest.mark.parametrize("copier", ["pickle", "deepcopy"])
@pytest.mark.parametrize("fixed_agents", [False, True])
def test_env_copied_mid_episode_flies_on_like_the_original(copier, fixed_agents):
    """A pickled (SuperSuit's ``concat_vec_envs_v1`` cloudpickles its env) or deep-copied env
    continues exactly as the original: the simulator's per-slot row views are re-bound to the
    copied buffers, not copied into arrays that the buffers no longer write."""
    import copy
    import pickle

    import marl_atc

    env = marl_atc.parallel_env(step_limit=40, fixed_agents=fixed_agents)
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step({a: int(rng.integers(7)) for a in env.agents})
    twin = pickle.loads(pickle.dumps(env)) if copier == "pickle" else copy.deepcopy(env)
    assert twin.sim.x_m.base is twin.sim.state.fbuf             # a view again, of the copy
    for _ in range(40):
        if not env.agents:
            break
        actions = {a: int(rng.integers(7)) for a in env.agents}
        out, out_twin = env.step(actions), twin.step(dict(actions))
        for d, d_twin in zip(out[:4], out_twin[:4], strict=True):
            assert d.keys() == d_twin.keys()
            for a in d:
                np.testing.assert_array_equal(d[a], d_twin[a])
    assert not env.agents and not twin.agents
    obs, _ = env.reset(seed=5)
    obs_twin, _ = twin.reset(seed=5)
    assert obs.keys() == obs_twin.keys() and len(obs) > 0
