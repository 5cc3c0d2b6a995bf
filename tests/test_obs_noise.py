"""Surveillance noise of the observation (``ObsSpec.noise_pos_m``, ``noise_alt_m``,
``noise_vel_mps``, ``dropout``; docs/design.md "Observations"): the noisy intruder features and
summaries against a plain per-aircraft loop fed the same draws, the statistics of the draws, the
seeding through the task and the faces, and that the default observation and the simulator (the
truth the metrics read) are untouched."""

from __future__ import annotations

import math

import numpy as np
import pytest

from marl_atc.sim import BatchedAirspace, ObsSpec, SimConfig
from marl_atc.sim.observation import (
    SurveillanceNoise,
    SurveillancePicture,
    draw_surveillance,
    intruder_feature_bounds,
    intruder_feature_names,
    observations,
)
from marl_atc.task import Task, TaskConfig

NOISY = dict(noise_pos_m=800.0, noise_alt_m=60.0, noise_vel_mps=6.0, dropout=0.2)
KINDS = ("basic", "cpa", "cpa_goal", "cpa_goal_body")


def busy_sim(seed: int = 3, steps: int = 40, n_airspaces: int = 2) -> BatchedAirspace:
    sim = BatchedAirspace(SimConfig(), n_airspaces=n_airspaces)
    sim.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        sim.step(rng.integers(0, 7, size=(n_airspaces, sim.n_slots)))
    return sim


def gens(*seeds: int) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in seeds]


def scenario_sim(aircraft: list[tuple], n_airspaces: int = 1) -> BatchedAirspace:
    """Aircraft ``(x_m, y_m, z_m, heading_deg)`` at 230 m/s on their goal, all present at t = 0
    in every airspace."""
    cfg = SimConfig()
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = [{"t_s": 0.0, "x_m": x, "y_m": y, "z_m": z, "heading_deg": h,
                             "speed_mps": 230.0, "desired_alt_m": z,
                             "desired_speed_mps": 230.0, "desired_heading_deg": h}
                            for x, y, z, h in aircraft]
    sim = BatchedAirspace(cfg, n_airspaces=n_airspaces)
    sim.reset(seed=0)
    assert (sim.present.sum(axis=1) == len(aircraft)).all()
    return sim


# ---------------------------------------------------------------------------- slow reference
def reference_observed(sim, pic: SurveillancePicture, b: int, i: int, k: int, kind: str,
                       lookahead_s: float):
    """One aircraft's intruder block and own summaries, the slow way: a loop over the others
    it does not miss, each as broadcast (its true state plus its error of ``pic``), the own
    aircraft exact; the features clipped to their bounds."""
    air = sim.config.airspace
    c = 4.0

    def true_state(j):
        h = math.radians(sim.heading_deg[b, j])
        return np.array([sim.x_m[b, j], sim.y_m[b, j], sim.z_m[b, j],
                         sim.speed_mps[b, j] * math.sin(h), sim.speed_mps[b, j] * math.cos(h),
                         sim.vz_mps[b, j]])

    def cpa(dx, dy, dvx, dvy):
        vv = dvx * dvx + dvy * dvy
        t = 0.0 if vv == 0 else min(max(-(dx * dvx + dy * dvy) / vv, 0.0), lookahead_s)
        return t, math.hypot(dx + t * dvx, dy + t * dvy)

    own = true_state(i)
    hg = math.radians(sim.desired_heading_deg[b, i])
    gvx, gvy = (sim.desired_speed_mps[b, i] * math.sin(hg),
                sim.desired_speed_mps[b, i] * math.cos(hg))
    lo, hi = intruder_feature_bounds(air, kind)
    rows, home, conv, n_pred = [], c, c, 0
    for j in np.flatnonzero(sim.present[b]):
        if j == i or (pic.dropped is not None and pic.dropped[b, i, j]):
            continue
        seen = true_state(j) + pic.error[b, j]
        dx, dy, dz, dvx, dvy, dvz = seen - own
        dist = math.hypot(dx, dy)
        vm = 2 * air.speed_max_mps
        feats = [dx / air.c1_radius_m, dy / air.c1_radius_m, dz / air.c1_half_height_m,
                 dvx / vm, dvy / vm, dist / air.c1_radius_m, 1.0]
        t, miss_h = cpa(dx, dy, dvx, dvy)
        miss_z = dz + t * dvz
        tg, g_h = cpa(dx, dy, seen[3] - gvx, seen[4] - gvy)
        g_z = seen[2] + tg * seen[5] - sim.desired_alt_m[b, i]
        predicted = miss_h < air.c2_radius_m and abs(miss_z) < air.c2_half_height_m
        # the summaries over every seen intruder
        home = min(home, max(g_h / air.c2_radius_m, abs(g_z) / air.c2_half_height_m))
        if t > 0:
            conv = min(conv, miss_h / air.c2_radius_m)
        n_pred += predicted
        key = dist
        if kind != "basic":
            if predicted:
                key = t / lookahead_s - 10.0
            elif t > 0:
                key = min(max(miss_h / air.c2_radius_m, abs(miss_z) / air.c2_half_height_m),
                          999.0)
            else:
                key = 1000.0 + dist / air.c1_radius_m
            feats += [t / lookahead_s, min(miss_h / air.c2_radius_m, c),
                      min(max(miss_z / air.c2_half_height_m, -c), c)]
        if kind in ("cpa_goal", "cpa_goal_body"):
            feats += [min(g_h / air.c2_radius_m, c), min(max(g_z / air.c2_half_height_m, -c), c)]
        if kind == "cpa_goal_body":
            h = math.radians(sim.heading_deg[b, i])
            ux, uy = math.sin(h), math.cos(h)
            mx, my = dx + t * dvx, dy + t * dvy
            feats += [(dx * ux + dy * uy) / air.c1_radius_m, (dx * uy - dy * ux) / air.c1_radius_m,
                      (dvx * ux + dvy * uy) / vm, (dvx * uy - dvy * ux) / vm,
                      min(max((mx * ux + my * uy) / air.c2_radius_m, -c), c),
                      min(max((mx * uy - my * ux) / air.c2_radius_m, -c), c)]
        rows.append((key, j, np.clip(feats, lo, hi)))
    rows.sort(key=lambda r: (r[0], r[1]))
    width = len(intruder_feature_names(kind))
    block = [f for _, _, f in rows[:k]] + [np.zeros(width)] * max(0, k - len(rows))
    summary = [min(max(home, 0.0), c), min(max(conv, 0.0), c), min(n_pred / 4.0, 1.0)]
    return np.concatenate(block), np.array(summary)


@pytest.mark.parametrize("kind", KINDS)
def test_noisy_features_match_loop_reference(kind):
    sim = busy_sim()
    air, k = sim.config.airspace, 4
    spec = ObsSpec(k, kind, summary=True, **NOISY)
    pic = draw_surveillance(sim.present, spec.noise, gens(11, 12))
    obs = observations(sim, air, k, kind, 300.0, None, True, picture=pic)
    # ObsSpec.compute draws exactly that picture from generators seeded alike
    np.testing.assert_array_equal(spec.compute(sim, rng=gens(11, 12)), obs)
    assert pic.dropped is not None and pic.dropped[sim.present].any()
    width = k * len(intruder_feature_names(kind))
    n_checked = 0
    for b, i in zip(*np.nonzero(sim.present), strict=True):
        block, summary = reference_observed(sim, pic, b, i, k, kind, 300.0)
        np.testing.assert_allclose(obs[b, i, 9:9 + width], block, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(obs[b, i, 9 + width:], summary, rtol=1e-5, atol=1e-6)
        n_checked += 1
    assert n_checked >= 10
    assert not obs[~sim.present].any()
    low, high = spec.bounds(air)
    assert ((obs[sim.present] >= low) & (obs[sim.present] <= high)).all()
    # the own state is the aircraft's own, exact
    np.testing.assert_array_equal(obs[..., :9], ObsSpec(k, kind).compute(sim)[..., :9])


def test_zero_picture_is_the_truth_bit_for_bit():
    """The noisy path with no error and no dropout computes exactly the default features."""
    sim = busy_sim(seed=5)
    b, m = sim.present.shape
    zero = SurveillancePicture(np.zeros((b, m, 6)), np.zeros((b, m, m), bool))
    for kind in KINDS:
        truth = ObsSpec(3, kind, summary=True).compute(sim)
        np.testing.assert_array_equal(
            observations(sim, sim.config.airspace, 3, kind, 300.0, None, True, picture=zero),
            truth)


# ---------------------------------------------------------------------------- the noise model
def test_errors_have_the_stated_sigmas_and_one_error_per_intruder():
    """Three parallel aircraft near the centre in 200 airspaces, K = 2 basic features: the
    observed-minus-true relative states have the stated σ per component (the own state exact),
    and the two observers of an intruder see the same error (ADS-B: per intruder per step)."""
    sim = scenario_sim([(0.0, 0.0, 8000.0, 90.0), (0.0, 4000.0, 8000.0, 90.0),
                        (0.0, -9000.0, 8000.0, 90.0)], n_airspaces=200)
    air = sim.config.airspace
    sig = (250.0, 250.0, 40.0, 4.0, 4.0)
    spec = ObsSpec(2, noise_pos_m=sig[0], noise_alt_m=sig[2], noise_vel_mps=sig[3])
    truth = ObsSpec(2).compute(sim)
    scale = np.array([air.c1_radius_m] * 2 + [air.c1_half_height_m]
                     + [2 * air.speed_max_mps] * 2)
    rngs = gens(*range(200))
    errors = []
    for _ in range(10):
        obs = spec.compute(sim, rng=rngs)
        # the gaps between the distances (>= 4 km) are far beyond the noise: the order of the
        # intruders is the true one
        for i in range(3):
            for kk in range(2):
                cols = slice(9 + 7 * kk, 9 + 7 * kk + 5)
                errors.append((obs[:, i, cols] - truth[:, i, cols]) * scale)
        # one error per intruder: aircraft 0 and 1 see aircraft 2 (their farthest) alike
        e0 = obs[:, 0, 16:21] - truth[:, 0, 16:21]
        e1 = obs[:, 1, 16:21] - truth[:, 1, 16:21]
        np.testing.assert_allclose(e0 * scale, e1 * scale, atol=0.05)
        assert (np.abs(e0) > 0).all()
    err = np.concatenate(errors)
    n = err.shape[0]
    assert n == 200 * 3 * 2 * 10
    for col, s in enumerate(sig):
        est = err[:, col].std()
        # the sample σ of n normals has a relative standard error of 1/sqrt(2n) (~0.9 %)
        assert abs(est / s - 1.0) < 5.0 / math.sqrt(2 * n), (col, est, s)
        assert abs(err[:, col].mean()) < 5.0 * s / math.sqrt(n)


def test_draws_have_the_stated_sigmas_and_dropout_share():
    present = np.ones((40, 30), bool)
    present[:, 25:] = False
    noise = SurveillanceNoise(pos_m=100.0, alt_m=20.0, vel_mps=3.0, dropout=0.3)
    pic = draw_surveillance(present, noise, np.random.default_rng(0))
    n = present.sum()
    for col, s in enumerate(noise.sigmas):
        est = pic.error[present][:, col].std()
        assert abs(est / s - 1.0) < 5.0 / math.sqrt(2 * n)
    assert not pic.error[~present].any()
    pairs = present[:, :, None] & present[:, None, :]
    np.einsum("bii->bi", pairs)[...] = False
    share = pic.dropped[pairs].mean()
    n_pairs = pairs.sum()
    assert abs(share - 0.3) < 5.0 * math.sqrt(0.3 * 0.7 / n_pairs)
    assert not pic.dropped[~(present[:, :, None] & present[:, None, :])].any()
    # components of σ = 0 stay exact, and no dropout draws no dropped mask
    only_alt = draw_surveillance(present, SurveillanceNoise(alt_m=5.0), np.random.default_rng(0))
    assert only_alt.dropped is None
    assert not only_alt.error[..., [0, 1, 3, 4, 5]].any() and only_alt.error[..., 2].any()


def test_dropout_share_in_the_observation():
    sim = scenario_sim([(0.0, 0.0, 8000.0, 90.0), (0.0, 20_000.0, 8000.0, 90.0)],
                       n_airspaces=100)
    spec = ObsSpec(1, dropout=0.35)
    rngs = gens(*range(100))
    valid = np.concatenate([spec.compute(sim, rng=rngs)[:, :2, 15].ravel() for _ in range(20)])
    n = valid.size
    assert abs((1.0 - valid.mean()) - 0.35) < 5.0 * math.sqrt(0.35 * 0.65 / n)
    # without position noise a seen intruder is observed exactly
    truth = ObsSpec(1).compute(sim)[:, :2]
    obs = spec.compute(sim, rng=rngs)[:, :2]
    seen = obs[..., 15] == 1.0
    np.testing.assert_array_equal(obs[seen], truth[seen])
    assert not obs[~seen][:, 9:].any()


def test_a_dropped_intruder_is_absent_as_if_it_were_not_there():
    """Aircraft 0 missing aircraft 1 observes (intruders and summaries) exactly what it would
    with aircraft 1 not in the airspace; the others still see it."""
    three = [(0.0, 0.0, 8000.0, 90.0), (15_000.0, 0.0, 8000.0, 270.0),
             (0.0, 25_000.0, 8300.0, 180.0)]
    sim = scenario_sim(three)
    without = scenario_sim([three[0], three[2]])
    b, m = sim.present.shape
    dropped = np.zeros((b, m, m), bool)
    dropped[0, 0, 1] = True
    pic = SurveillancePicture(np.zeros((b, m, 6)), dropped)
    for kind in KINDS:
        spec = ObsSpec(2, kind, summary=True)
        obs = observations(sim, sim.config.airspace, 2, kind, 300.0, None, True, picture=pic)
        np.testing.assert_allclose(obs[0, 0], spec.compute(without)[0, 0], atol=1e-6)
        truth = spec.compute(sim)
        np.testing.assert_array_equal(obs[0, 1:3], truth[0, 1:3])
        assert not np.array_equal(obs[0, 0], truth[0, 0])


def test_nearest_is_chosen_on_the_noisy_picture():
    """Two intruders at 10 and 10.5 km: with 2 km position noise the one shown first is the one
    *observed* nearer, sometimes the truly farther one."""
    sim = scenario_sim([(0.0, 0.0, 8000.0, 90.0), (0.0, 10_000.0, 8000.0, 90.0),
                        (0.0, -10_500.0, 8000.0, 90.0)], n_airspaces=50)
    obs = ObsSpec(2, noise_pos_m=2000.0).compute(sim, rng=gens(*range(50)))[:, 0]
    d0, d1 = obs[:, 9 + 5], obs[:, 16 + 5]
    assert (d0 <= d1).all()
    farther_first = obs[:, 9 + 1] < 0          # the one south (truly 10.5 km) shown first
    assert 0 < farther_first.sum() < 50


# ---------------------------------------------------------------------------- seeding
def test_task_seeding_same_seed_same_observations():
    sim = busy_sim()
    spec = ObsSpec(3, "cpa", summary=True, **NOISY)

    def observed(**seed):
        task = Task(TaskConfig(obs=spec))
        task.seed(sim.n_airspaces, **seed)
        return [task.observe(sim) for _ in range(3)]

    a, b = observed(seed=7), observed(seed=7)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], a[1])                   # a fresh draw every observation
    assert not np.array_equal(a[0], observed(seed=8)[0])
    # seeds=[...] per airspace: airspace b draws only from its own generator
    per, other_first = observed(seeds=[7, 9])[0], observed(seeds=[5, 9])[0]
    np.testing.assert_array_equal(per[1], other_first[1])
    assert not np.array_equal(per[0], other_first[0])
    # an airspace's picture does not depend on the others in the batch
    pic_all = draw_surveillance(sim.present, spec.noise, gens(1, 2))
    pic_one = draw_surveillance(sim.present[1:], spec.noise, gens(2))
    np.testing.assert_array_equal(pic_all.error[1:], pic_one.error)
    np.testing.assert_array_equal(pic_all.dropped[1:], pic_one.dropped)
    # the task's state carries the generators: a restored task continues the stream
    task = Task(TaskConfig(obs=spec))
    task.seed(sim.n_airspaces, seed=3)
    task.observe(sim)
    state = task.state_dict()
    other = Task(TaskConfig(obs=spec))
    other.load_state_dict(state)
    np.testing.assert_array_equal(task.observe(sim), other.observe(sim))


def test_seeds_equal_seed_for_one_airspace():
    sim = busy_sim(n_airspaces=1)
    spec = ObsSpec(2, **NOISY)
    t1, t2 = Task(TaskConfig(obs=spec)), Task(TaskConfig(obs=spec))
    t1.seed(1, seed=42)
    t2.seed(1, seeds=[42])
    np.testing.assert_array_equal(t1.observe(sim), t2.observe(sim))


def test_pettingzoo_reset_seed_reproduces_noisy_observations():
    from marl_atc.env.airspace import AirspaceParallelEnv

    def episode(seed, obs):
        env = AirspaceParallelEnv(obs=obs)
        out = [env.reset(seed=seed)[0]]
        rng = np.random.default_rng(0)
        for _ in range(15):
            acts = {a: int(rng.integers(0, 7)) for a in env.agents}
            out.append(env.step(acts)[0])
        return env, out

    spec = ObsSpec(2, "cpa", **NOISY)
    env_a, a = episode(5, spec)
    _, b = episode(5, spec)
    for x, y in zip(a, b, strict=True):
        assert x.keys() == y.keys()
        for agent in x:
            np.testing.assert_array_equal(x[agent], y[agent])
    # the same traffic without noise: the own features are the same, the intruders differ
    _, truth = episode(5, ObsSpec(2, "cpa"))
    last = a[-1]
    assert any(not np.array_equal(last[g], truth[-1][g]) for g in last)
    for x, y in zip(a, truth, strict=True):
        for agent in x:
            np.testing.assert_array_equal(x[agent][:9], y[agent][:9])
    # a second episode with the same seed starts from the same noise again
    again = env_a.reset(seed=5)[0]
    for agent in again:
        np.testing.assert_array_equal(again[agent], a[0][agent])


def test_torchrl_set_seed_reproduces_noisy_observations():
    from marl_atc.rl.env import AirspaceGraphEnv
    from marl_atc.rl.keys import GROUP

    spec = ObsSpec(2, **NOISY)

    def first_obs(**kw):
        env = AirspaceGraphEnv(n_airspaces=2, obs=spec)
        if "seed" in kw:
            env.set_seed(kw["seed"])
        else:
            env.set_seeds(kw["seeds"])
        return env.reset()[GROUP, "observation"].numpy()

    np.testing.assert_array_equal(first_obs(seed=3), first_obs(seed=3))
    assert not np.array_equal(first_obs(seed=3), first_obs(seed=4))
    np.testing.assert_array_equal(first_obs(seeds=[3, 4]), first_obs(seeds=[3, 4]))


# ---------------------------------------------------------------------------- the default path
def test_default_spec_is_unchanged_and_draws_nothing(monkeypatch):
    import marl_atc.sim.obs_spec as obs_spec_module

    assert ObsSpec().to_dict() == {"n_intruders": 0, "intruder_features": "basic",
                                   "cpa_lookahead_s": 300.0}
    assert ObsSpec(2, "cpa", summary=True).to_dict() == {
        "n_intruders": 2, "intruder_features": "cpa", "cpa_lookahead_s": 300.0, "summary": True}
    assert not ObsSpec(2).noisy and not ObsSpec(noise_pos_m=5.0).noisy   # nothing to carry it

    def no_draw(*args, **kwargs):
        raise AssertionError("a noiseless observation drew surveillance noise")

    monkeypatch.setattr(obs_spec_module, "draw_surveillance", no_draw)
    sim = busy_sim()
    for kind in KINDS:
        spec = ObsSpec(3, kind, summary=True, prev_action=True, exit_time=True)
        task = Task(TaskConfig(obs=spec))
        task.seed(sim.n_airspaces, seed=1)
        got = task.observe(sim)
        assert task.obs_rngs is None and "obs_rngs" not in task.state_dict()
        np.testing.assert_array_equal(got, observations(sim, sim.config.airspace, 3, kind,
                                                        300.0, None, True, True, True))
        # a generator passed to a noiseless spec is not touched
        g = np.random.default_rng(0)
        before = g.bit_generator.state
        np.testing.assert_array_equal(spec.compute(sim, rng=g), got)
        assert g.bit_generator.state == before


def test_noise_leaves_the_simulator_records_and_metrics_alone():
    """The same actions with and without observation noise: the simulator's state, its
    generators, records and LoS events are identical."""
    def fly(spec):
        sim = BatchedAirspace(SimConfig(), n_airspaces=2)
        task = Task(TaskConfig(obs=spec))
        sim.reset(seed=4)
        task.seed(2, seed=4)
        task.sync(sim)
        rng = np.random.default_rng(1)
        for _ in range(150):
            task.observe(sim)
            task.begin_step(sim)
            res = sim.step(rng.integers(0, 7, size=(2, sim.n_slots)))
            task.rewards(sim, res)
        return sim, task

    a, ta = fly(ObsSpec(4, "cpa_goal", summary=True))
    b, tb = fly(ObsSpec(4, "cpa_goal", summary=True, **NOISY))
    for name in ("x_m", "y_m", "z_m", "heading_deg", "speed_mps", "vz_mps", "present",
                 "controllable", "step_count", "los_events", "crash_events", "n_exited"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.los_events.sum() > 0
    for k in range(2):
        np.testing.assert_array_equal(a.finished_records(k), b.finished_records(k))
        assert a.state.rngs[k].bit_generator.state == b.state.rngs[k].bit_generator.state
    np.testing.assert_array_equal(ta.phi, tb.phi)


# ---------------------------------------------------------------------------- values
@pytest.mark.parametrize("name", ["noise_pos_m", "noise_alt_m", "noise_vel_mps", "dropout"])
def test_bad_noise_values_name_the_field(name):
    bad = [-1.0, float("nan"), float("inf"), True, "0.1"]
    if name == "dropout":
        bad.append(1.5)
    for value in bad:
        with pytest.raises(ValueError, match=f"obs.{name}"):
            ObsSpec(**{name: value})
    assert getattr(ObsSpec(**{name: 1}), name) == 1.0                  # stored as a float
    assert type(getattr(ObsSpec(**{name: np.float32(0.5)}), name)) is float


def test_noisy_spec_round_trips_as_plain_data():
    from marl_atc.training.config import TrainConfig, config_to_dict, train_config_from_dict

    spec = ObsSpec(3, "cpa", summary=True, noise_pos_m=150, noise_alt_m=30.0,
                   noise_vel_mps=np.float64(3.0), dropout=0.05)
    data = spec.to_dict()
    assert data["noise_pos_m"] == 150.0 and data["dropout"] == 0.05
    assert "noise_alt_m" in data and "noise_vel_mps" in data
    assert ObsSpec.of(data) == spec and hash(ObsSpec.of(data)) == hash(spec)
    assert "dropout" not in ObsSpec(3, "cpa", noise_pos_m=10.0).to_dict()
    cfg = config_to_dict(TrainConfig(obs=spec))
    assert cfg["obs"] == data
    assert train_config_from_dict(cfg).obs == spec


def test_a_noisy_spec_needs_a_generator_and_learned_policies_accept_one():
    import torch

    from marl_atc.baselines import LearnedPolicy, policy_inputs
    from marl_atc.sim.compact import present_slots

    sim = busy_sim()
    spec = ObsSpec(2, **NOISY)
    with pytest.raises(ValueError, match="generator"):
        spec.compute(sim)
    with pytest.raises(ValueError, match="one generator per airspace"):
        spec.compute(sim, rng=gens(1))
    layout = present_slots(sim.present)
    want = layout.gather(spec.compute(sim, rng=gens(1, 2)))
    np.testing.assert_array_equal(policy_inputs(sim, spec, rng=gens(1, 2))["obs"].numpy(), want)
    policy = LearnedPolicy(torch.nn.Linear(spec.dim, 7), spec, obs_rng=gens(1, 2))
    np.testing.assert_array_equal(policy.inputs(sim)["obs"].numpy(), want)


def test_learned_policies_derive_their_noise_from_the_run_seeds():
    """Without an ``obs_rng`` a learned policy's ``reset`` gives each run its own generator
    from the run's seed (the same for every policy flying it), alone or grouped."""
    import torch

    from marl_atc.baselines import GroupedPolicy, LearnedPolicy, policy_inputs
    from marl_atc.baselines.base import POLICY_STREAM

    class Net(torch.nn.Module):
        def __init__(self, dim):
            super().__init__()
            self.head = torch.nn.Linear(dim, 7)

        def forward(self, obs, mask, adj_all, adj_c1, adj_c2):
            return self.head(obs)

    sim = busy_sim()
    spec = ObsSpec(2, "cpa", **NOISY)
    net = Net(spec.dim)
    a, b = LearnedPolicy(net, spec, tag=1), LearnedPolicy(net, spec, tag=2)
    a.reset(sim, [5, 6])
    b.reset(sim, [5, 6])
    want = policy_inputs(sim, spec, rng=[np.random.default_rng(
        np.random.SeedSequence([s, POLICY_STREAM, 3])) for s in (5, 6)])["obs"]
    assert torch.equal(a.inputs(sim)["obs"], want) and torch.equal(b.inputs(sim)["obs"], want)
    grouped = GroupedPolicy([LearnedPolicy(net, spec), LearnedPolicy(net, spec)], [[0], [1]])
    grouped.reset(sim, [5, 6])
    assert grouped.act(sim).shape == (2, sim.n_slots)
    # a noiseless policy builds no generator
    plain = LearnedPolicy(net, ObsSpec(2, "cpa"))
    plain.reset(sim, [5, 6])
    assert plain.obs_rng is None
