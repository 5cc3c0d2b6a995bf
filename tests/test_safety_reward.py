"""The safety terms of the reward (RewardConfig.los_penalty, intrusion_penalty,
predicted_penalty, vertical_closing_penalty; conf/reward/safety.yaml) against plain
per-aircraft loops."""

import math

import numpy as np
import pytest
from reference import loop_predicted_depth, loop_vertical_closing
from tasked import TaskedSim

from marl_atc.baselines.simple import sim_nominal_actions
from marl_atc.sim import BatchedAirspace, SimConfig
from marl_atc.sim.goal import at_goal
from marl_atc.task import RewardConfig, terms
from marl_atc.task.reward import compute, predicted_threat, safety_cost, vertical_closing

SAFETY = dict(los_penalty=-100.0, intrusion_penalty=-10.0, predicted_penalty=-3.0)


def loop_intrusion_depth(sim, b, i):
    """1 − (the smallest max(d_h/R_C2, |dz|/H_C2) over the other present aircraft), if < 1."""
    air = sim.config.airspace
    near = math.inf
    for j in range(sim.n_slots):
        if j != i and sim.present[b, j]:
            d = math.hypot(sim.x_m[b, j] - sim.x_m[b, i], sim.y_m[b, j] - sim.y_m[b, i])
            dz = abs(sim.z_m[b, j] - sim.z_m[b, i])
            near = min(near, max(d / air.c2_radius_m, dz / air.c2_half_height_m))
    return max(0.0, 1.0 - near)


def test_predicted_threat_and_safety_cost_against_loops():
    rng = np.random.default_rng(0)
    from marl_atc.sim.config import AirspaceConfig

    air = AirspaceConfig()
    b, m = 3, 6
    t = rng.uniform(-10, 300, (b, m, m)) * (rng.random((b, m, m)) > 0.2)
    mh = rng.uniform(0, 30_000, (b, m, m))
    mz = rng.uniform(-1500, 1500, (b, m, m))
    valid = rng.random((b, m, m)) > 0.3
    for margin, buffer_z_m, opening in ((1.0, 0.0, False), (2.0, 0.0, False),
                                        (1.0, 200.0, False), (1.0, 200.0, True)):
        got = predicted_threat(t, mh, mz, valid, air, margin, buffer_z_m, opening)
        for bb in range(b):
            for i in range(m):
                ref = 0.0
                for j in range(m):
                    if valid[bb, i, j] and (t[bb, i, j] > 0 or opening):
                        close = max(mh[bb, i, j] / 10_000.0,
                                    abs(mz[bb, i, j]) / (600.0 + buffer_z_m))
                        ref = max(ref, min(max(1 - close / margin, 0.0), 1.0))
                assert got[bb, i] == pytest.approx(ref, abs=1e-12)
    # a converging pair predicted exactly H_C2 apart: no threat for the C2 box, one buffered
    pair = (np.full((1, 1, 1), 60.0), np.zeros((1, 1, 1)), np.full((1, 1, 1), 600.0),
            np.ones((1, 1, 1), bool), air)
    edge, buffered = predicted_threat(*pair), predicted_threat(*pair, buffer_z_m=200.0)
    assert edge[0, 0] == 0.0 and buffered[0, 0] == pytest.approx(0.25)
    # the same pair once it opens (CPA now): no threat, unless opening pairs count
    opened = (np.zeros((1, 1, 1)),) + pair[1:]
    assert predicted_threat(*opened, buffer_z_m=200.0)[0, 0] == 0.0
    assert predicted_threat(*opened, buffer_z_m=200.0, opening=True)[0, 0] == pytest.approx(0.25)
    rew = RewardConfig(**SAFETY)
    new = rng.integers(0, 3, (b, m))
    near = np.where(rng.random((b, m)) < 0.5, rng.uniform(0, 2, (b, m)), np.inf)
    depth = rng.random((b, m))
    got = safety_cost(new, near, depth, rew)
    for bb in range(b):
        for i in range(m):
            ref = -100.0 * new[bb, i] - 3.0 * depth[bb, i]
            if near[bb, i] < 1:
                ref += -10.0 * (1 - near[bb, i])
            assert got[bb, i] == pytest.approx(ref, abs=1e-12)
    assert not RewardConfig().safety and rew.safety
    with pytest.raises(ValueError, match="intrusion_penalty"):
        RewardConfig(intrusion_penalty=1.0).validate()
    with pytest.raises(ValueError, match="predicted_penalty"):
        RewardConfig(predicted_penalty=math.nan).validate()
    for bad in (-1.0, math.nan):
        with pytest.raises(ValueError, match="predicted_buffer_z_m"):
            RewardConfig(predicted_buffer_z_m=bad).validate()


@pytest.mark.parametrize("permanent, grow, buffer_z_m, opening, closing",
                         [(False, False, 0.0, False, False), (True, False, 0.0, False, False),
                          (False, True, 0.0, False, False), (False, False, 200.0, False, False),
                          (False, False, 200.0, True, False), (False, False, 0.0, False, True),
                          (False, True, 0.0, False, True)])
def test_core_safety_reward_against_loop(permanent, grow, buffer_z_m, opening, closing):
    """Two sims fly the same seeded traffic and actions, one with the paper's reward and one with
    the safety terms: the difference of their rewards, per aircraft present at the step's start
    (controllable or not) and not crashed, is the safety cost written out per pair; a crash
    pays the crash penalty alone; ``reward.compute`` gives the same rewards.  ``grow``:
    dense Poisson traffic from 2 slots, so the slots grow during steps; ``buffer_z_m``: the
    predicted-intrusion term's vertical buffer (``predicted_buffer_z_m``); ``opening``: whether
    it counts the pairs no longer approaching (``predicted_opening``); ``closing``: the
    vertical-closing cost is on (``vertical_closing_penalty``, its default 100 m buffer)."""
    rew_kw = dict(crash_penalty=-500.0)
    closing_penalty = -20.0 if closing else 0.0
    sims = []
    for extra in ({}, dict(SAFETY, predicted_buffer_z_m=buffer_z_m, predicted_opening=opening,
                           vertical_closing_penalty=closing_penalty)):
        cfg = SimConfig()
        cfg.airspace.uncontrollable_permanent = permanent
        if grow:
            cfg.initial_slots = 2
            cfg.traffic.mode, cfg.traffic.density = "poisson", 3.0
        sims.append(TaskedSim(BatchedAirspace(cfg, n_airspaces=2),
                              RewardConfig(**rew_kw, **extra)))
    paper, safe = sims
    for s in sims:
        s.reset(seed=5)
    rng = np.random.default_rng(1)
    seen = dict(los=0, depth=0, pred=0, uncontrollable=0, crash=0, opening=0, closing=0)
    for _ in range(300):
        acts = np.where(rng.random((2, paper.n_slots)) < 0.7, 0,
                        rng.integers(0, 7, (2, paper.n_slots)))
        in_c2_before = safe.in_c2.copy()
        phi_before = safe.phi.copy()
        z_before = safe.z_m.copy()
        m0 = safe.n_slots
        r0, r1 = paper.step(acts), safe.step(acts)
        seen["grown"] = seen.get("grown", 0) + (safe.n_slots > m0)
        if safe.n_slots > m0:
            in_c2_before = np.pad(in_c2_before, ((0, 0), (0, safe.n_slots - m0),
                                                 (0, safe.n_slots - m0)))
            phi_before = np.pad(phi_before, ((0, 0), (0, safe.n_slots - m0)))
            z_before = np.pad(z_before, ((0, 0), (0, safe.n_slots - m0)),
                              constant_values=np.nan)
        flew = r1.was_present & safe.present & ~r1.spawned
        assert np.array_equal(paper.x_m, safe.x_m) and np.array_equal(r0.crashed, r1.crashed)
        air = safe.config.airspace
        z, s_, h = safe.diffs()
        goal = at_goal(z, s_, h, air)
        cost = np.zeros_like(r1.reward)
        for b in range(2):
            for i in range(safe.n_slots):
                if not r1.was_present[b, i]:
                    assert r1.reward[b, i] == 0.0
                    continue
                if r1.crashed[b, i]:
                    seen["crash"] += 1
                    assert r1.reward[b, i] == r0.reward[b, i]
                    continue
                new = sum(1 for j in range(safe.n_slots)
                          if safe.in_c2[b, i, j] and not in_c2_before[b, i, j])
                depth = loop_intrusion_depth(safe, b, i) if safe.present[b, i] else 0.0
                pred = (loop_predicted_depth(safe, b, i, buffer_z_m=buffer_z_m, opening=opening)
                        if safe.present[b, i] else 0.0)
                closed = loop_vertical_closing(safe, z_before, flew, b, i) if closing else 0.0
                cost[b, i] = -100.0 * new - 10.0 * depth - 3.0 * pred + closing_penalty * closed
                seen["closing"] += closed
                assert r1.reward[b, i] - r0.reward[b, i] == pytest.approx(cost[b, i], abs=1e-9)
                seen["los"] += new
                seen["depth"] += depth > 0
                seen["pred"] += pred > 0
                if opening and safe.present[b, i]:     # an opening pair changed the cost
                    seen["opening"] += pred != loop_predicted_depth(safe, b, i,
                                                                    buffer_z_m=buffer_z_m)
                seen["uncontrollable"] += (not r1.was_controllable[b, i]) and cost[b, i] < 0
        in_c2 = safe.nearest_c2_norm < 1.0
        ref = compute(goal, in_c2, r1.was_controllable, phi_before, safe.phi,
                      safe.reward_config, crashed=r1.crashed, safety=cost,
                      was_present=r1.was_present)
        np.testing.assert_allclose(r1.reward, ref, atol=1e-9)
        if safe.done.any():
            for s in sims:
                s.reset(mask=safe.done.copy())
    assert min(seen["los"], seen["depth"], seen["pred"], seen["uncontrollable"]) > 0, seen
    assert (seen["grown"] > 0) == grow
    assert (seen["opening"] > 0) == opening, seen
    assert (seen["closing"] > 0) == closing, seen


def test_vertical_closing_cases():
    """One aircraft 5 km from another at 8 000 m (the other one level): stepping down to 8 500
    (inside C2) and to 8 700 (the box 100 m taller) closes on it; to 8 800 does not; climbing
    away does not; the same step 12 km away (outside R_C2) does not; a step that passes the
    other's level and ends nearer closes; no move, or a slot whose aircraft changed, never."""
    from marl_atc.sim.config import AirspaceConfig

    air = AirspaceConfig()
    hd = np.array([[[np.inf, 5_000.0], [5_000.0, np.inf]]])
    far = np.array([[[np.inf, 12_000.0], [12_000.0, np.inf]]])
    both = np.ones((1, 2), bool)

    def own(z0, z1, hdist=hd, flew=both, buffer_z_m=100.0):
        got = vertical_closing(np.array([[z0, 8000.0]]), np.array([[z1, 8000.0]]), hdist, flew,
                               air, buffer_z_m)
        assert got[0, 1] == 0.0        # the other aircraft did not move
        return got[0, 0]

    assert own(8600.0, 8500.0) == 1.0
    assert own(8800.0, 8700.0) == 1.0
    assert own(8800.0, 8700.0, buffer_z_m=0.0) == 0.0
    assert own(8900.0, 8800.0) == 0.0
    assert own(8600.0, 8700.0) == 0.0
    assert own(8600.0, 8500.0, hdist=far) == 0.0
    assert own(8050.0, 7980.0) == 1.0
    assert own(8600.0, 8600.0) == 0.0
    assert own(8600.0, 8500.0, flew=np.array([[False, True]])) == 0.0
    for bad in (-1.0, math.nan):
        with pytest.raises(ValueError, match="vertical_closing_buffer_z_m"):
            RewardConfig(vertical_closing_buffer_z_m=bad).validate()
    with pytest.raises(ValueError, match="vertical_closing_penalty"):
        RewardConfig(vertical_closing_penalty=5.0).validate()


def test_los_penalty_once_per_entry_for_both_aircraft():
    """A head-on pair at one level: the step it enters C2 both aircraft pay los_penalty once;
    every step inside C2 both pay intrusion_penalty·(1 − d/R_C2), also the one made
    uncontrollable (whose paper reward is 0)."""
    def sim_with(reward):
        cfg = SimConfig()
        cfg.traffic.mode = "scenario"
        cfg.traffic.scenario = [
            {"x_m": -15_000.0 + dx, "y_m": 0.0, "z_m": 8000.0, "heading_deg": h,
             "speed_mps": 230.0, "desired_alt_m": 8000.0, "desired_speed_mps": 230.0,
             "desired_heading_deg": h} for dx, h in ((0.0, 90.0), (30_000.0, 270.0))]
        sim = TaskedSim(BatchedAirspace(cfg, n_airspaces=1), reward)
        sim.reset(seed=0)
        return sim

    paper = sim_with(RewardConfig())
    safe = sim_with(RewardConfig(los_penalty=-100.0, intrusion_penalty=-10.0))
    noop = np.zeros((1, paper.n_slots), np.int64)
    entries = uncontrollable_paid = 0
    was_in_c2 = False
    while True:
        r0, r1 = paper.step(noop), safe.step(noop)
        if r1.crashed.any() or not safe.present[0, :2].all():
            break
        d = abs(safe.x_m[0, 1] - safe.x_m[0, 0])
        entered = bool(safe.in_c2[0, 0, 1]) and not was_in_c2
        expected = -100.0 * entered - 10.0 * max(0.0, 1.0 - d / 10_000.0)
        np.testing.assert_allclose(r1.reward[0, :2] - r0.reward[0, :2], expected, atol=1e-12)
        entries += entered
        if expected < 0 and not r1.was_controllable[0, :2].all():
            assert (r0.reward[0, :2][~r1.was_controllable[0, :2]] == 0.0).all()
            uncontrollable_paid += 1
        was_in_c2 = bool(safe.in_c2[0, 0, 1])
    assert entries == 1 and uncontrollable_paid >= 2


def test_present_pair_cpa_terms_equal_the_dense_computation(monkeypatch):
    """The predicted-intrusion depth and the predicted-separation potential, computed on the
    present aircraft in groups of airspaces (``pairs.cpa_present``, ``[B_g, P, P]``) and
    scattered back, are bit for bit the dense ``[B, M, M]`` formulas, on dense Poisson traffic
    in 128 mostly empty slots."""
    from marl_atc.sim import compact
    from marl_atc.sim.observation import cpa_blocks
    from marl_atc.sim.pairs import cpa_present, present_pair_term
    from marl_atc.task.reward import separation_potential

    monkeypatch.setattr(compact, "GROUP_PAIRS", 0.0)     # every distinct count apart

    rew = RewardConfig(**SAFETY, predicted_conflict_potential=0.5, predicted_margin=2.0)
    cfg = SimConfig(initial_slots=128, grow_slots=False)
    cfg.traffic.mode, cfg.traffic.density = "poisson", 2.0
    sim = BatchedAirspace(cfg, n_airspaces=6)
    sim.reset(seed=2)
    rng = np.random.default_rng(2)
    threats = seen_groups = 0
    for step in range(160):
        sim.step(np.where(rng.random((6, sim.n_slots)) < 0.8, 0,
                          rng.integers(0, 7, (6, sim.n_slots))))
        if step % 20:
            continue
        p = sim.present
        valid = p[:, :, None] & p[:, None, :] & ~np.eye(sim.n_slots, dtype=bool)
        with np.errstate(invalid="ignore", divide="ignore"):
            t, mh, mz, _ = cpa_blocks(sim, cfg.airspace, cfg.cpa_lookahead_s)
            depth = predicted_threat(t, mh, mz, valid, cfg.airspace)
            sep = separation_potential(t, mh, mz, valid, cfg.airspace, rew)
        groups = [c.view.slots for c in cpa_present(sim.state, sim.config)]
        assert max((g.n for g in groups), default=0) < sim.n_slots // 2
        seen_groups = max(seen_groups, len(groups))
        got = present_pair_term(sim.state, sim.config, lambda t, mh, mz, v: predicted_threat(
            t, mh, mz, v, cfg.airspace))
        assert np.array_equal(got, depth)
        assert np.array_equal(terms.separation_term(sim.state, sim.config, rew)[p], sep[p])
        threats += np.count_nonzero(depth)
    assert threats > 0 and seen_groups > 1


@pytest.mark.parametrize("grow", [False, True])
def test_efficiency_terms_against_loop(grow):
    """maneuver_penalty and exit_penalty: two sims fly the same seeded traffic and actions, one
    with the safety reward and one that adds the efficiency terms.  Per aircraft present at the
    step's start and not crashed, the reward difference is maneuver_penalty when it was
    controllable and flew an action other than 0, plus exit_penalty when it exited away from
    its desired state (read from the exit record), written out per aircraft."""
    eff = dict(maneuver_penalty=-0.5, exit_penalty=-7.0)
    sims = []
    for extra in ({}, eff):
        cfg = SimConfig()
        cfg.traffic.mode, cfg.traffic.density = "poisson", 3.0
        if grow:
            cfg.initial_slots = 2
        sims.append(TaskedSim(BatchedAirspace(cfg, n_airspaces=2),
                              RewardConfig(crash_penalty=-500.0, **SAFETY, **extra)))
    base, eff_sim = sims
    for s in sims:
        s.reset(seed=3)
    rng = np.random.default_rng(4)
    seen = dict(maneuver=0, bad_exit=0, good_exit=0)
    for _ in range(400):
        # mostly nominal, so that some aircraft exit at their desired state
        acts = np.where(rng.random((2, base.n_slots)) < 0.9, sim_nominal_actions(eff_sim),
                        rng.integers(0, 7, (2, base.n_slots)))
        ids = eff_sim.agent_id.copy()
        r0, r1 = base.step(acts), eff_sim.step(acts)
        assert np.array_equal(base.x_m, eff_sim.x_m)
        exits = {}
        for b in range(2):
            for rec in eff_sim.finished_records(b):
                exits[(b, int(rec["agent_id"]))] = bool(rec["correct_exit"])
        for b in range(2):
            for i in range(r1.reward.shape[1]):
                if not r1.was_present[b, i] or r1.crashed[b, i]:
                    assert r1.reward[b, i] == r0.reward[b, i]
                    continue
                ref = 0.0
                if r1.was_controllable[b, i] and acts[b, i] != 0:
                    ref -= 0.5
                    seen["maneuver"] += 1
                if r1.exited[b, i]:
                    correct = exits[(b, int(ids[b, i]))]
                    seen["good_exit" if correct else "bad_exit"] += 1
                    ref -= 0.0 if correct else 7.0
                assert r1.reward[b, i] - r0.reward[b, i] == pytest.approx(ref, abs=1e-9)
        if eff_sim.done.any():
            for s in sims:
                s.reset(mask=eff_sim.done.copy())
    assert min(seen.values()) > 0, seen
    assert RewardConfig(maneuver_penalty=-1.0).costs and not RewardConfig(exit_penalty=-1.0).safety
    with pytest.raises(ValueError, match="exit_penalty"):
        RewardConfig(exit_penalty=2.0).validate()


def test_density_scaled_los_penalty_against_a_loop():
    """``los_penalty_ref_aircraft``: on dense no-action traffic the scaled reward differs from
    the fixed one by exactly ``los_penalty·(scale − 1)·(new LoS entries)`` per aircraft, where
    scale = clip(aircraft present in the airspace at s' / ref, 1, scale_max), counted by a loop."""
    def sim_with(reward):
        cfg = SimConfig()
        cfg.traffic.mode, cfg.traffic.density = "poisson", 3.0
        sim = TaskedSim(BatchedAirspace(cfg, n_airspaces=3), reward)
        sim.reset(seed=4)
        return sim

    ref_n, cap = 6.0, 2.5
    fixed = sim_with(RewardConfig(**SAFETY))
    scaled = sim_with(RewardConfig(**SAFETY, los_penalty_ref_aircraft=ref_n,
                                   los_penalty_scale_max=cap))
    seen = {"scaled": 0, "capped": 0}
    for _ in range(400):
        n0 = fixed.n_conflicts.copy()
        noop = np.zeros((3, fixed.n_slots), np.int64)
        r0, r1 = fixed.step(noop), scaled.step(noop)
        new = fixed.n_conflicts - np.pad(n0, ((0, 0), (0, fixed.n_slots - n0.shape[1])))
        for b in range(3):
            n_present = sum(bool(v) for v in fixed.present[b])
            scale = min(max(n_present / ref_n, 1.0), cap)
            for i in range(fixed.n_slots):
                # a newcomer (not present at s) earns nothing; a crash's reward replaces the costs
                flew = r0.was_present[b, i] and not r0.crashed[b, i]
                expected = -100.0 * (scale - 1.0) * new[b, i] if flew else 0.0
                assert r1.reward[b, i] - r0.reward[b, i] == pytest.approx(expected, abs=1e-9)
                if new[b, i] and scale > 1:
                    seen["scaled"] += 1
                    seen["capped"] += scale == cap
    assert seen["scaled"] > 0 and seen["capped"] > 0, seen


def test_density_scaled_los_penalty_rejects_bad_settings():
    with pytest.raises(ValueError, match="los_penalty_ref_aircraft"):
        RewardConfig(los_penalty_ref_aircraft=-1.0).validate()
    with pytest.raises(ValueError, match="los_penalty_scale_max"):
        RewardConfig(los_penalty_scale_max=0.5).validate()
