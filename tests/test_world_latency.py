"""World options of the flight (docs/design.md, "World options"): command latency
(``WorldConfig.command_delay_steps``) and non-compliance (``WorldConfig.noncompliant_fraction``),
each against a slow, obviously-right reference: a plain loop over aircraft that keeps its own
queue of actions per aircraft and applies ``dynamics.apply_actions``' deltas."""

from __future__ import annotations

import copy
import math
from collections import deque
from pathlib import Path

import numpy as np
import pytest
from reference import reference_fly

from marl_atc.sim import BatchedAirspace, SimConfig
from marl_atc.sim.config import WorldConfig
from marl_atc.sim.dynamics import apply_actions
from marl_atc.sim.snapshot import restore, snapshot

ROOT = Path(__file__).resolve().parents[1]
AIR = SimConfig().airspace


def world_config(delay: int = 0, fraction: float = 0.0, **traffic) -> SimConfig:
    cfg = SimConfig()
    cfg.world.command_delay_steps = delay
    cfg.world.noncompliant_fraction = fraction
    for k, v in traffic.items():
        if k == "initial_slots":
            cfg.initial_slots = v
        else:
            setattr(cfg.traffic, k, v)
    return cfg


def separated_scenario() -> list[dict]:
    """Four aircraft 1300 m apart in altitude (beyond C1's ±1200 m), crossing the centre: with
    turns and speed changes only, nobody ever comes near C2, so nobody loses control and no
    random number is drawn during the steps."""
    out = []
    for k, (z, h) in enumerate(((6000, 0), (7300, 90), (8600, 180), (9900, 270))):
        r = 60_000.0
        x, y = -r * math.sin(math.radians(h)), -r * math.cos(math.radians(h))
        out.append({"x_m": x, "y_m": y, "z_m": float(z), "heading_deg": float(h),
                    "speed_mps": 230.0, "desired_alt_m": float(z), "desired_speed_mps": 230.0,
                    "desired_heading_deg": float(h), "pair": k})
    return out


def scenario_config(delay: int = 0, fraction: float = 0.0) -> SimConfig:
    cfg = world_config(delay, fraction)
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = separated_scenario()
    return cfg


def random_actions(sim: BatchedAirspace, rng: np.random.Generator, low: int = 0) -> np.ndarray:
    return rng.integers(low, 7, sim.present.shape)


# ---------------------------------------------------------------- command latency
@pytest.mark.parametrize("delay", [0, 1, 2, 3])
@pytest.mark.parametrize("traffic", ["training", "poisson"])
def test_commands_follow_a_per_aircraft_queue_reference(delay, traffic):
    """Random actions (uncontrollable aircraft among them), slots growing mid-run: after every
    step each aircraft's commands are those of a per-aircraft FIFO of d actions, the action
    given d steps earlier applied with apply_actions; the counters and StepResult report the
    actions given, ``applied`` the ones that took effect."""
    if traffic == "training":
        cfg = world_config(delay, initial_slots=4)
    else:
        cfg = world_config(delay, mode="poisson", density=4.0, duration_s=900.0,
                           initial_slots=2)
    sim = BatchedAirspace(cfg, 2)
    sim.reset(seed=3)
    rng = np.random.default_rng(7)
    ref: dict[tuple[int, int], list] = {}
    slots_seen, locked, compared = {sim.n_slots}, 0, 0
    for _ in range(120):
        for b, i in zip(*np.nonzero(sim.present), strict=True):
            key = (int(b), int(sim.agent_id[b, i]))
            if key not in ref:   # a newcomer: its entry commands, nothing pending
                ref[key] = [deque([0] * delay), float(sim.alt_cmd_m[b, i]),
                            float(sim.speed_mps[b, i]), float(sim.heading_cmd_deg[b, i]), 0]
        actions = random_actions(sim, rng)
        running = sim.present & ~sim.done[:, None]
        locked += int(np.count_nonzero(running & ~sim.controllable))
        expect_given = np.zeros(actions.shape, np.int64)
        expect_applied = np.zeros(actions.shape, np.int64)
        todo = []
        for b, i in zip(*np.nonzero(running), strict=True):
            entry = ref[(int(b), int(sim.agent_id[b, i]))]
            queue = entry[0]
            given = int(actions[b, i]) if sim.controllable[b, i] else 0
            queue.append(given)
            applied = queue.popleft()
            alt, spd, hdg = apply_actions(np.array([applied]), np.array([entry[1]]),
                                          np.array([entry[2]]), np.array([entry[3]]), cfg.airspace)
            entry[1:4] = float(alt[0]), float(spd[0]), float(hdg[0])
            entry[4] += given != 0
            expect_given[b, i], expect_applied[b, i] = given, applied
            todo.append((b, i, int(sim.agent_id[b, i]), entry, given))
        res = sim.step(actions)
        m0 = actions.shape[1]
        np.testing.assert_array_equal(res.actions[:, :m0], expect_given)
        np.testing.assert_array_equal(res.applied[:, :m0], expect_applied)
        for b, i, aid, entry, given in todo:
            if not (sim.present[b, i] and sim.agent_id[b, i] == aid):
                continue     # it left in this step
            assert (sim.alt_cmd_m[b, i], sim.speed_mps[b, i], sim.heading_cmd_deg[b, i]) == \
                tuple(entry[1:4]), (b, i, aid)
            assert sim.n_actions[b, i] == entry[4] and sim.last_action[b, i] == given
            compared += 1
        slots_seen.add(sim.n_slots)
        assert sim.pending_actions.shape == (delay, 2, sim.n_slots)
    assert compared > 500 and len(slots_seen) > 1
    if traffic == "training":
        assert locked > 0      # the uncontrollable rule was exercised


def test_a_climb_takes_effect_exactly_d_steps_later_and_flies_like_the_reference():
    """One aircraft, d = 2: a climb at step 0 and a right turn at step 1 change the commands
    after steps 2 and 3 (the aircraft flies straight and level until then), and the flown path
    follows the 0.1 s reference integrator fed with the delayed commands."""
    cfg = scenario_config(delay=2)
    cfg.traffic.scenario = separated_scenario()[2:3]
    sim = BatchedAirspace(cfg, 1)
    sim.reset(seed=0)
    z0, h0 = float(sim.z_m[0, 0]), float(sim.heading_deg[0, 0])
    queue = deque([0, 0])
    alt_c, spd_c, hdg_c = z0, float(sim.speed_mps[0, 0]), h0
    rx, ry, rz, rh = (float(v[0, 0]) for v in (sim.x_m, sim.y_m, sim.z_m, sim.heading_deg))
    alt_cmds = []
    for k, act in enumerate([1, 6, 0, 0, 0, 2, 0, 0, 0]):
        queue.append(act)
        applied = queue.popleft()
        alt_c, spd_c, hdg_c = (float(v[0]) for v in apply_actions(
            np.array([applied]), np.array([alt_c]), np.array([spd_c]), np.array([hdg_c]), AIR))
        actions = np.zeros((1, sim.n_slots), np.int64)
        actions[0, 0] = act
        sim.step(actions)
        alt_cmds.append(float(sim.alt_cmd_m[0, 0]))
        assert (sim.alt_cmd_m[0, 0], sim.speed_mps[0, 0], sim.heading_cmd_deg[0, 0]) == \
            (alt_c, spd_c, hdg_c), k
        _, rx, ry, rz, rh = reference_fly(rx, ry, rz, rh, spd_c, alt_c, spd_c, hdg_c,
                                          AIR.decision_dt_s)[-1]
        assert np.hypot(sim.x_m[0, 0] - rx, sim.y_m[0, 0] - ry) < 3.0
        assert abs(sim.z_m[0, 0] - rz) < 1.5
        assert abs((sim.heading_deg[0, 0] - rh + 180) % 360 - 180) < 1e-6
        if k < 2:
            assert sim.z_m[0, 0] == z0 and sim.heading_deg[0, 0] == h0
    assert alt_cmds == [z0, z0, z0 + 100, z0 + 100, z0 + 100, z0 + 100, z0 + 100, z0, z0]
    assert sim.n_actions[0, 0] == 3 and sim.last_action[0, 0] == 0


@pytest.mark.parametrize("delay", [1, 2])
def test_delayed_sim_equals_the_ideal_one_fed_the_shifted_actions(delay):
    """Without conflicts (nobody loses control), a sim with delay d given actions a_k flies bit
    for bit as the ideal sim given a_{k-d} (0 for k < d); the counters count what was given."""
    rng = np.random.default_rng(5)
    late = BatchedAirspace(scenario_config(delay), 2)
    ideal = BatchedAirspace(scenario_config(0), 2)
    late.reset(seed=1)
    ideal.reset(seed=1)
    given = [random_actions(late, rng, low=3) for _ in range(40)]   # speed and heading only
    shifted = [np.zeros_like(given[0])] * delay + given[:-delay]
    for a, s in zip(given, shifted, strict=True):
        ra, rs = late.step(a), ideal.step(s)
        np.testing.assert_array_equal(ra.applied, rs.actions)
        for name in ("x_m", "y_m", "z_m", "heading_deg", "speed_mps", "alt_cmd_m",
                     "heading_cmd_deg", "vz_mps", "present", "controllable", "in_c1"):
            np.testing.assert_array_equal(getattr(late, name), getattr(ideal, name), name)
        assert late.controllable[late.present].all()
    np.testing.assert_array_equal(late.n_actions - ideal.n_actions,
                                  sum(g != 0 for g in given[-delay:]) * late.present)


def test_delay_zero_is_the_default_bit_for_bit():
    """An explicit d = 0, p = 0 world equals the default config over a busy episode (the full
    check is benchmarks/golden.py and tests/test_golden.py)."""
    sims = [BatchedAirspace(SimConfig(), 3), BatchedAirspace(world_config(0, 0.0), 3)]
    rng = np.random.default_rng(2)
    for sim in sims:
        sim.reset(seed=4)
    for _ in range(80):
        a = random_actions(sims[0], rng)
        r0, r1 = sims[0].step(a), sims[1].step(a)
        assert r0.applied is r0.actions or np.array_equal(r0.applied, r0.actions)
        np.testing.assert_array_equal(r1.applied, r0.applied)
        for f in ("fbuf", "ibuf", "bbuf", "pbuf", "controllable"):
            np.testing.assert_array_equal(getattr(sims[0].state, f), getattr(sims[1].state, f))
    assert sims[0].pending_actions.shape == (0, 3, sims[0].n_slots)
    assert [r.bit_generator.state for r in sims[0].rngs] == \
        [r.bit_generator.state for r in sims[1].rngs]


def test_delay_edited_between_steps_requeues_and_the_constants_follow():
    """The config may be edited in place: a new delay rebuilds the step constants and the
    queue, and a command takes effect d steps after it is given under the new delay."""
    cfg = scenario_config(0)
    sim = BatchedAirspace(cfg, 1)
    sim.reset(seed=0)
    i = 0
    z0 = float(sim.alt_cmd_m[0, i])
    sim.step(np.zeros((1, sim.n_slots), np.int64))
    cfg.world.command_delay_steps = 3
    climb = np.zeros((1, sim.n_slots), np.int64)
    climb[0, i] = 1
    sim.step(climb)
    assert sim._c.delay == 3 and sim.pending_actions.shape == (3, 1, sim.n_slots)
    for _ in range(3):
        assert sim.alt_cmd_m[0, i] == z0
        sim.step(np.zeros_like(climb))
    assert sim.alt_cmd_m[0, i] == z0 + 100
    # a shorter delay: queued actions keep their given step, an overdue one is dropped
    sim.step(climb)                      # step j: due at j + 3
    sim.step(np.zeros_like(climb))
    cfg.world.command_delay_steps = 1    # now due at j + 1, already past: dropped
    for _ in range(3):
        sim.step(np.zeros_like(climb))
        assert sim.alt_cmd_m[0, i] == z0 + 100
    assert sim.pending_actions.shape == (1, 1, sim.n_slots)
    sim.step(climb)                      # given under d = 1: takes effect at the next step
    assert sim.alt_cmd_m[0, i] == z0 + 100
    sim.step(np.zeros_like(climb))
    assert sim.alt_cmd_m[0, i] == z0 + 200


def test_snapshot_mid_episode_with_latency_continues_identically():
    cfg = world_config(2, 0.3)
    sim = BatchedAirspace(cfg, 2)
    sim.reset(seed=9)
    rng = np.random.default_rng(9)
    for _ in range(25):
        sim.step(random_actions(sim, rng))
    assert np.count_nonzero(sim.pending_actions)
    snap = snapshot(sim)
    actions = [random_actions(sim, rng) for _ in range(40)]
    twin = BatchedAirspace(copy.deepcopy(cfg), 2)
    restore(twin, snap)
    for a in actions:
        r0, r1 = sim.step(a), twin.step(a)
        np.testing.assert_array_equal(r0.applied, r1.applied)
        for f in ("fbuf", "ibuf", "bbuf", "pbuf", "pending_actions", "controllable"):
            np.testing.assert_array_equal(getattr(sim.state, f), getattr(twin.state, f))
    assert [r.bit_generator.state for r in sim.rngs] == [r.bit_generator.state for r in twin.rngs]


def test_fork_keeps_the_pending_actions_and_assumes_compliance():
    cfg = world_config(2, 1.0)
    sim = BatchedAirspace(cfg, 2)
    sim.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(3):
        sim.step(random_actions(sim, rng))
    assert sim.noncompliant[sim.present].all()
    fork = sim.fork(np.array([1, 0, 1]))
    np.testing.assert_array_equal(fork.pending_actions, sim.pending_actions[:, [1, 0, 1]])
    assert not fork.noncompliant.any()
    again = sim.fork(np.array([0, 1, 1]), out=fork)
    assert again is fork
    np.testing.assert_array_equal(fork.pending_actions, sim.pending_actions[:, [0, 1, 1]])


# ---------------------------------------------------------------- non-compliance
def test_noncompliant_aircraft_keep_their_commands_for_the_whole_episode():
    cfg = world_config(0, 0.5)
    sim = BatchedAirspace(cfg, 4)
    sim.reset(seed=11)
    rng = np.random.default_rng(11)
    first: dict[tuple[int, int], tuple] = {}
    flag: dict[tuple[int, int], bool] = {}
    changed: dict[tuple[int, int], bool] = {}
    for _ in range(300):
        for b, i in zip(*np.nonzero(sim.present), strict=True):
            key = (int(b), int(sim.agent_id[b, i]))
            cmds = (sim.alt_cmd_m[b, i], sim.speed_mps[b, i], sim.heading_cmd_deg[b, i])
            if key not in first:
                first[key], flag[key] = cmds, bool(sim.noncompliant[b, i])
            else:
                assert flag[key] == sim.noncompliant[b, i]
                changed[key] = changed.get(key, False) or cmds != first[key]
        # a non-compliant aircraft stays controllable in the mask: the controller does not know
        mask = sim.action_mask()
        nc = sim.present & sim.noncompliant & sim.controllable
        assert mask[nc].all()
        before = sim.n_actions.copy()
        actions = random_actions(sim, rng)
        res = sim.step(actions)
        # its actions are counted as commanded, and none takes effect
        assert np.all(res.applied[:, :before.shape[1]][nc] == 0)
        assert np.all(res.actions[:, :before.shape[1]][nc] == actions[nc])
        if sim.done.all():
            break
    nc_keys = [k for k in first if flag[k]]
    ok_keys = [k for k in first if not flag[k] and k in changed]
    assert len(nc_keys) > 10 and len(ok_keys) > 10
    assert not any(changed.get(k, False) for k in nc_keys)
    assert np.mean([changed[k] for k in ok_keys]) > 0.9


@pytest.mark.parametrize("fraction", [0.05, 0.2, 0.7])
def test_the_drawn_share_is_near_the_fraction(fraction):
    """Over ~2000 entries the share lies within 5 binomial standard deviations."""
    cfg = world_config(0, fraction)
    sim = BatchedAirspace(cfg, 50)
    n = hits = 0
    for seed in range(4):
        sim.reset(seed=seed)
        n += int(np.count_nonzero(sim.present))
        hits += int(np.count_nonzero(sim.present & sim.noncompliant))
    sd = math.sqrt(n * fraction * (1 - fraction))
    assert n >= 1900 and abs(hits - n * fraction) < 5 * sd, (hits, n)


def test_fraction_one_makes_everybody_noncompliant_and_each_draw_is_per_airspace():
    sim = BatchedAirspace(world_config(0, 1.0), 3)
    sim.reset(seed=0)
    assert sim.noncompliant[sim.present].all()
    # an airspace's draws do not depend on the batch: airspace b alone draws the same flags
    batch = BatchedAirspace(world_config(0, 0.4), 3)
    batch.reset(seeds=[5, 6, 7])
    alone = BatchedAirspace(world_config(0, 0.4), 1)
    alone.reset(seeds=[6])
    np.testing.assert_array_equal(batch.noncompliant[1] & batch.present[1],
                                  alone.noncompliant[0] & alone.present[0])


def test_the_ideal_world_draws_no_random_number_at_entry():
    """Scenario traffic without conflicts draws nothing during the steps: the generator's
    state after an episode is its state after the reset; non-compliance draws at entry."""
    for fraction, draws in ((0.0, False), (0.3, True)):
        sim = BatchedAirspace(scenario_config(0, fraction), 1)
        rng0 = np.random.default_rng(np.random.SeedSequence([4, 0]))
        sim.reset(seeds=[4])
        rng = np.random.default_rng(0)
        for _ in range(30):
            sim.step(random_actions(sim, rng, low=3))
        assert (sim.rngs[0].bit_generator.state != rng0.bit_generator.state) == draws


# ---------------------------------------------------------------- validation and plumbing
@pytest.mark.parametrize("field, value", [
    ("command_delay_steps", -1), ("command_delay_steps", 1.5), ("noncompliant_fraction", 1.5),
    ("noncompliant_fraction", -0.1), ("noncompliant_fraction", float("nan")),
])
def test_bad_values_name_the_field(field, value):
    cfg = SimConfig()
    setattr(cfg.world, field, value)
    with pytest.raises(ValueError, match=f"world.{field}"):
        BatchedAirspace(cfg, 1)


def test_flat_keywords_reach_the_world():
    from marl_atc.env import parallel_env
    from marl_atc.env.options import FLAT_KWARGS, build_config

    assert {"command_delay_steps", "noncompliant_fraction", "world"} <= set(FLAT_KWARGS)
    env = parallel_env(command_delay_steps=2, noncompliant_fraction=0.25)
    assert env.sim.config.world.command_delay_steps == 2
    assert env.sim.config.world.noncompliant_fraction == 0.25
    env.reset(seed=0)
    assert env.sim.pending_actions.shape[0] == 2
    cfg, _ = build_config(world=WorldConfig(command_delay_steps=3), noncompliant_fraction=0.1)
    assert (cfg.world.command_delay_steps, cfg.world.noncompliant_fraction) == (3, 0.1)
    with pytest.raises(ValueError, match="command_delay_steps"):
        parallel_env(command_delay_steps=2.5)
    with pytest.raises(ValueError, match="world.noncompliant_fraction"):
        parallel_env(noncompliant_fraction=2.0)
    with pytest.raises(TypeError, match="command_delay_steps"):
        parallel_env(comand_delay_steps=2)


def test_evaluation_config_composes_the_world_and_the_day_flies_it():
    from hydra import compose, initialize_config_dir
    from hydra.errors import ConfigCompositionException
    from omegaconf import OmegaConf

    from marl_atc.evaluation.config import register_configs
    from marl_atc.evaluation.protocol import day_config

    register_configs()
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = OmegaConf.to_object(compose("evaluate", overrides=[
            "world.command_delay_steps=2", "world.noncompliant_fraction=0.1"]))
        assert cfg.world == WorldConfig(command_delay_steps=2, noncompliant_fraction=0.1)
        assert OmegaConf.to_object(compose("evaluate")).world.ideal
        with pytest.raises(ConfigCompositionException):
            compose("evaluate", overrides=["world.comand_delay_steps=2"])
        with pytest.raises(ConfigCompositionException):
            compose("evaluate", overrides=["world.command_delay_steps=two"])
    bad = copy.deepcopy(cfg)
    bad.world.noncompliant_fraction = 3.0
    with pytest.raises(ValueError, match="world.noncompliant_fraction"):
        bad.validate()
    day = day_config(1.0, 600.0, world=cfg.world)
    assert day.world == cfg.world and day.world is not cfg.world
    assert day_config(1.0, 600.0).world.ideal


def test_evaluation_run_records_its_world(tmp_path):
    from marl_atc.evaluation.config import EvalConfig
    from marl_atc.evaluation.runner import run_evaluation

    cfg = EvalConfig(baselines=["noop", "nominal"], densities=[1.0], seeds=[0], duration_s=300.0,
                     out_dir=str(tmp_path), progress=False, plots=False,
                     world=WorldConfig(command_delay_steps=2))
    out = run_evaluation(cfg, log=lambda _m: None)
    assert "command_delay_steps=2" in (out / "summary.md").read_text()
