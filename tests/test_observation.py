"""Observation features against plain per-aircraft loops (model.md §2; intruder sets "basic" and
"cpa")."""

import math

import numpy as np
import pytest

from marl_atc.sim import BatchedAirspace, ObsSpec, SimConfig
from marl_atc.sim.observation import (
    dense_intruder_features,
    intruder_feature_names,
    intruder_features,
    obs_dim,
    observations,
)


def busy_sim(seed: int = 3, steps: int = 40, **kw) -> BatchedAirspace:
    sim = BatchedAirspace(SimConfig(**kw), n_airspaces=2)
    sim.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        sim.step(rng.integers(0, 7, size=(2, sim.n_slots)))
    return sim


def reference_intruders(sim, b, i, k, kind, lookahead_s):
    """One aircraft's intruder block, the slow way: loop over the others."""
    air = sim.config.airspace

    def state(j):
        h = math.radians(sim.heading_deg[b, j])
        return (sim.x_m[b, j], sim.y_m[b, j], sim.z_m[b, j],
                sim.speed_mps[b, j] * math.sin(h), sim.speed_mps[b, j] * math.cos(h),
                sim.vz_mps[b, j])

    xi, yi, zi, vxi, vyi, vzi = state(i)
    rows = []
    for j in np.flatnonzero(sim.present[b]):
        if j == i:
            continue
        xj, yj, zj, vxj, vyj, vzj = state(j)
        dx, dy, dz, dvx, dvy, dvz = xj - xi, yj - yi, zj - zi, vxj - vxi, vyj - vyi, vzj - vzi
        dist = math.hypot(dx, dy)
        feats = [dx / air.c1_radius_m, dy / air.c1_radius_m, dz / air.c1_half_height_m,
                 dvx / (2 * air.speed_max_mps), dvy / (2 * air.speed_max_mps),
                 dist / air.c1_radius_m, 1.0]
        key = dist
        if kind in ("cpa", "cpa_goal", "cpa_goal_body"):
            vv = dvx * dvx + dvy * dvy
            t = 0.0 if vv == 0 else min(max(-(dx * dvx + dy * dvy) / vv, 0.0), lookahead_s)
            miss_h = math.hypot(dx + t * dvx, dy + t * dvy)
            miss_z = dz + t * dvz
            if miss_h < air.c2_radius_m and abs(miss_z) < air.c2_half_height_m:
                key = t / lookahead_s - 10.0          # predicted intrusion: soonest first
            elif t > 0:                                # approaching: closest CPA first
                key = min(max(miss_h / air.c2_radius_m, abs(miss_z) / air.c2_half_height_m),
                          999.0)
            else:                                      # diverging: by distance
                key = 1000.0 + dist / air.c1_radius_m
            feats += [t / lookahead_s, min(miss_h / air.c2_radius_m, 4.0),
                      min(max(miss_z / air.c2_half_height_m, -4.0), 4.0)]
        if kind in ("cpa_goal", "cpa_goal_body"):
            # own aircraft back on its goal: desired heading and speed, at its desired altitude
            hg = math.radians(sim.desired_heading_deg[b, i])
            sg = sim.desired_speed_mps[b, i]
            gvx, gvy = vxj - sg * math.sin(hg), vyj - sg * math.cos(hg)
            vv = gvx * gvx + gvy * gvy
            tg = 0.0 if vv == 0 else min(max(-(dx * gvx + dy * gvy) / vv, 0.0), lookahead_s)
            g_h = math.hypot(dx + tg * gvx, dy + tg * gvy)
            g_z = zj + tg * vzj - sim.desired_alt_m[b, i]
            feats += [min(g_h / air.c2_radius_m, 4.0),
                      min(max(g_z / air.c2_half_height_m, -4.0), 4.0)]
        if kind == "cpa_goal_body":
            ux, uy = math.sin(math.radians(sim.heading_deg[b, i])), \
                math.cos(math.radians(sim.heading_deg[b, i]))
            mx, my = dx + t * dvx, dy + t * dvy
            vm = 2 * air.speed_max_mps
            feats += [(dx * ux + dy * uy) / air.c1_radius_m, (dx * uy - dy * ux) / air.c1_radius_m,
                      (dvx * ux + dvy * uy) / vm, (dvx * uy - dvy * ux) / vm,
                      min(max((mx * ux + my * uy) / air.c2_radius_m, -4.0), 4.0),
                      min(max((mx * uy - my * ux) / air.c2_radius_m, -4.0), 4.0)]
        rows.append((key, j, feats))
    rows.sort(key=lambda r: (r[0], r[1]))
    width = len(intruder_feature_names(kind))
    out = [f for _, _, f in rows[:k]]
    out += [[0.0] * width] * (k - len(out))
    return np.array(out).reshape(-1)


@pytest.mark.parametrize("kind", ["basic", "cpa", "cpa_goal", "cpa_goal_body"])
def test_intruder_features_match_loop_reference(kind):
    sim = busy_sim()
    k = 4
    obs = observations(sim, sim.config.airspace, k, kind, 300.0)
    assert obs.shape == (2, sim.n_slots, obs_dim(k, kind))
    n_checked = 0
    for b in range(2):
        for i in np.flatnonzero(sim.present[b]):
            ref = reference_intruders(sim, b, i, k, kind, 300.0)
            np.testing.assert_allclose(obs[b, i, 9:], ref, rtol=1e-5, atol=1e-6)
            n_checked += 1
    assert n_checked >= 10
    assert not obs[~sim.present].any()


def test_cpa_features_rank_a_predicted_intrusion_first():
    """A far aircraft on a collision course outranks a near one flying parallel."""
    def ac(x, y, heading):
        return {"t_s": 0.0, "x_m": x, "y_m": y, "z_m": 8000.0, "heading_deg": heading,
                "speed_mps": 230.0, "desired_alt_m": 8000.0, "desired_speed_mps": 230.0,
                "desired_heading_deg": heading}

    cfg = SimConfig()
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = [ac(0, 0, 90.0), ac(0, 15_000, 90.0), ac(60_000, 0, 270.0)]
    sim = BatchedAirspace(cfg, n_airspaces=1)
    sim.reset(seed=0)
    basic = observations(sim, cfg.airspace, 1)[0, 0, 9:]
    cpa = ObsSpec(n_intruders=1, intruder_features="cpa").compute(sim)[0, 0, 9:]
    assert basic[1] == pytest.approx(0.5)                       # nearest: the parallel one
    assert cpa[0] == pytest.approx(2.0) and cpa[1] == pytest.approx(0.0)   # the head-on one
    assert cpa[7] == pytest.approx(60_000 / 460 / 300)          # t_cpa / lookahead
    assert cpa[8] == pytest.approx(0.0, abs=1e-9)               # miss distance 0


def test_unknown_intruder_feature_set_is_rejected():
    with pytest.raises(ValueError, match="intruder_features"):
        obs_dim(2, "fancy")
    with pytest.raises(ValueError, match="intruder_features.*fancy"):
        ObsSpec(intruder_features="fancy")


@pytest.mark.parametrize("kind", ["basic", "cpa", "cpa_goal"])
def test_obs_spec_is_the_observation_functions_with_its_settings(kind):
    """``ObsSpec`` computes exactly :func:`observations` with its three settings, and its width,
    names and bounds agree with it."""
    sim = busy_sim()
    spec = ObsSpec(n_intruders=3, intruder_features=kind, cpa_lookahead_s=240.0)
    obs = spec.compute(sim)
    np.testing.assert_array_equal(obs, observations(sim, sim.config.airspace, 3, kind, 240.0))
    assert obs.shape[-1] == spec.dim == obs_dim(3, kind) == len(spec.feature_names)
    assert len(set(spec.feature_names)) == spec.dim
    assert spec.feature_names[9] == "intruder0_dx"
    low, high = spec.bounds(sim.config.airspace)
    assert low.shape == high.shape == (spec.dim,)
    present = obs[sim.present]
    assert ((present >= low) & (present <= high)).all()


def test_obs_spec_plain_data_and_validation():
    spec = ObsSpec(n_intruders=np.int64(2), intruder_features="cpa", cpa_lookahead_s=300)
    assert spec == ObsSpec(2, "cpa") and hash(spec) == hash(ObsSpec(2, "cpa"))
    assert type(spec.n_intruders) is int and type(spec.cpa_lookahead_s) is float
    assert spec.to_dict() == {"n_intruders": 2, "intruder_features": "cpa",
                              "cpa_lookahead_s": 300.0}
    assert ObsSpec.from_dict(spec.to_dict()) == spec
    assert ObsSpec.from_dict({}) == ObsSpec() == ObsSpec.of(None)
    assert ObsSpec.of({"n_intruders": 2, "intruder_features": "cpa"}) == spec
    with pytest.raises(ValueError, match="unknown observation setting.*n_intruder'"):
        ObsSpec.from_dict({"n_intruder": 2})
    for bad, named in ((dict(n_intruders=-1), "n_intruders.*-1"),
                       (dict(n_intruders=1.5), "n_intruders.*1.5"),
                       (dict(n_intruders=True), "n_intruders"),
                       (dict(cpa_lookahead_s=0.0), "cpa_lookahead_s"),
                       (dict(cpa_lookahead_s=float("inf")), "cpa_lookahead_s")):
        with pytest.raises(ValueError, match=named):
            ObsSpec(**bad)
    with pytest.raises(TypeError, match="ObsSpec"):
        ObsSpec.of(3)
    with pytest.raises(AttributeError):
        spec.n_intruders = 4                                   # frozen


def reference_summary(sim, b, i, lookahead_s=300.0):
    """One aircraft's own summaries, the slow way: loop over every other present aircraft
    (the unclipped intruder features of :func:`reference_intruders` give the CPA numbers)."""
    air = sim.config.airspace
    home, conv, n_pred = 4.0, 4.0, 0
    others = [j for j in np.flatnonzero(sim.present[b]) if j != i]
    hi, hg = math.radians(sim.heading_deg[b, i]), math.radians(sim.desired_heading_deg[b, i])
    for j in others:
        hj = math.radians(sim.heading_deg[b, j])
        dx, dy = sim.x_m[b, j] - sim.x_m[b, i], sim.y_m[b, j] - sim.y_m[b, i]
        vxj, vyj = sim.speed_mps[b, j] * math.sin(hj), sim.speed_mps[b, j] * math.cos(hj)
        for goal in (False, True):
            s = sim.desired_speed_mps[b, i] if goal else sim.speed_mps[b, i]
            h = hg if goal else hi
            dvx, dvy = vxj - s * math.sin(h), vyj - s * math.cos(h)
            vv = dvx * dvx + dvy * dvy
            t = 0.0 if vv == 0 else min(max(-(dx * dvx + dy * dvy) / vv, 0.0), lookahead_s)
            miss_h = math.hypot(dx + t * dvx, dy + t * dvy)
            z_j = sim.z_m[b, j] + t * sim.vz_mps[b, j]
            if goal:
                close = max(miss_h / air.c2_radius_m,
                            abs(z_j - sim.desired_alt_m[b, i]) / air.c2_half_height_m)
                home = min(home, close)
            else:
                miss_z = z_j - (sim.z_m[b, i] + t * sim.vz_mps[b, i])
                if t > 0:
                    conv = min(conv, miss_h / air.c2_radius_m)
                if miss_h < air.c2_radius_m and abs(miss_z) < air.c2_half_height_m:
                    n_pred += 1
    return np.array([home, conv, min(n_pred / 4.0, 1.0)])


def test_summary_and_previous_action_match_loop_reference():
    sim = busy_sim(steps=60)
    spec = ObsSpec(n_intruders=2, intruder_features="cpa_goal", summary=True, prev_action=True)
    obs = spec.compute(sim)
    assert obs.shape[-1] == spec.dim == 9 + 2 * 12 + 3 + 7 == len(spec.feature_names)
    assert spec.feature_names[-10:-7] == ("home_closeness", "converging_miss_h", "n_predicted")
    rng = np.random.default_rng(0)
    acts = rng.integers(0, 7, size=(2, sim.n_slots))
    sim.step(acts)
    obs = spec.compute(sim)
    low, high = spec.bounds(sim.config.airspace)
    assert ((obs[sim.present] >= low) & (obs[sim.present] <= high)).all()
    checked = 0
    for b, i in zip(*np.nonzero(sim.present), strict=True):
        np.testing.assert_allclose(obs[b, i, -10:-7], reference_summary(sim, b, i), atol=1e-5)
        onehot = np.zeros(7)
        if sim.entry_step[b, i] < sim.step_count[b]:   # flew the last step (not a newcomer)
            onehot[acts[b, i] if sim.controllable[b, i] else 0] = 1.0
            checked += 1
        # an aircraft uncontrollable at the step flew action 0
        np.testing.assert_array_equal(obs[b, i, -7:], onehot)
    assert checked > 5
    assert not obs[~sim.present].any()
    # The flags are opt-in: without them the plain-data form is the one older checkpoints hold.
    assert "summary" not in ObsSpec(2, "cpa").to_dict()
    assert ObsSpec.from_dict(spec.to_dict()) == spec
    with pytest.raises(ValueError, match="obs.summary"):
        ObsSpec(summary="yes")

def reference_exit_time(x, y, speed, heading_deg, radius, lookahead_s):
    """Time to leave the circle flying straight on, the slow way: bisection on the distance from
    the centre (inside at t = 0; the circle is convex, so it is crossed once), / lookahead and
    clipped to [0, 1]."""
    h = math.radians(heading_deg)
    vx, vy = speed * math.sin(h), speed * math.cos(h)

    def outside(t):
        return math.hypot(x + vx * t, y + vy * t) >= radius

    if not outside(lookahead_s):
        return 1.0
    lo, hi = 0.0, lookahead_s
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if outside(mid) else (mid, hi)
    return hi / lookahead_s


def test_exit_times_match_loop_reference():
    sim = busy_sim(steps=150)
    spec = ObsSpec(n_intruders=1, intruder_features="cpa", summary=True, exit_time=True,
                   cpa_lookahead_s=900.0)
    obs = spec.compute(sim)
    assert obs.shape[-1] == spec.dim == 9 + 10 + 3 + 2 == len(spec.feature_names)
    assert spec.feature_names[-2:] == ("t_exit", "t_exit_goal")
    low, high = spec.bounds(sim.config.airspace)
    assert ((obs[sim.present] >= low) & (obs[sim.present] <= high)).all()
    # the columns before them are the observation without the flag
    np.testing.assert_array_equal(obs[..., :-2],
                                  ObsSpec(1, "cpa", 900.0, summary=True).compute(sim))
    radius = sim.config.airspace.radius_m
    near = 0
    for b, i in zip(*np.nonzero(sim.present), strict=True):
        ref = [reference_exit_time(sim.x_m[b, i], sim.y_m[b, i], sim.speed_mps[b, i],
                                   sim.heading_deg[b, i], radius, 900.0),
               reference_exit_time(sim.x_m[b, i], sim.y_m[b, i], sim.desired_speed_mps[b, i],
                                   sim.desired_heading_deg[b, i], radius, 900.0)]
        np.testing.assert_allclose(obs[b, i, -2:], ref, atol=1e-5)
        near += ref[0] < 1.0
    assert near > 3          # the reference is exercised below the clip, not only at 1
    assert not obs[~sim.present].any()
    assert "exit_time" not in ObsSpec(2, "cpa").to_dict()
    assert ObsSpec.from_dict(spec.to_dict()) == spec
    with pytest.raises(ValueError, match="obs.exit_time"):
        ObsSpec(exit_time=1)


class StateOnly:
    """The state attributes of a simulator, without its methods (``present_cpa``)."""

    def __init__(self, sim):
        self._sim = sim

    def __getattr__(self, name):
        if name == "present_cpa":
            raise AttributeError(name)
        return getattr(self._sim, name)


def poisson_sim(steps: int = 150, seed: int = 4, n_airspaces: int = 8) -> BatchedAirspace:
    """Poisson traffic of mixed density (0.5–2×) in fixed 128-slot airspaces, as the avoidance
    training env pads ``poisson_mixed`` traffic: most slots are empty, some were used and
    freed, and the airspaces' counts differ."""
    cfg = SimConfig(initial_slots=128, grow_slots=False)
    cfg.traffic.mode, cfg.traffic.density, cfg.traffic.density_max = "poisson", 0.5, 2.0
    sim = BatchedAirspace(cfg, n_airspaces=n_airspaces)
    sim.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        sim.step(np.where(rng.random((n_airspaces, sim.n_slots)) < 0.8, 0,
                          rng.integers(0, 7, (n_airspaces, sim.n_slots))))
    return sim


@pytest.mark.parametrize("kind", ["basic", "cpa", "cpa_goal", "cpa_goal_body"])
@pytest.mark.parametrize("k", [1, 6, 200])
def test_present_only_intruder_features_equal_the_dense_computation(kind, k, monkeypatch):
    """The intruder features computed on the present aircraft (``[B_g, P, P]`` blocks for
    groups of airspaces, scattered back) are bit for bit the dense ``[B, M, M]`` computation,
    on a state where most slots are empty and some were freed by aircraft that left; K beyond
    the present count included."""
    from marl_atc.sim import compact

    # no cost per group: airspaces of every distinct count are computed apart
    monkeypatch.setattr(compact, "GROUP_PAIRS", 0.0)
    sim = poisson_sim()
    n_present = sim.present.sum(axis=1)
    assert n_present.max() < sim.n_slots // 2 and n_present.min() > 1
    assert sim.n_exited.sum() > 0                 # freed slots sit between the present ones
    assert len(compact.present_groups(sim.present)) > 3
    air = sim.config.airspace
    fast = intruder_features(sim, air, k, kind, 300.0)
    dense = dense_intruder_features(sim, air, k, kind, 300.0)
    assert fast.shape == dense.shape == (8, sim.n_slots, k * len(intruder_feature_names(kind)))
    assert np.array_equal(fast, dense)
    # a state object without the core's shared CPA (BatchedAirspace.present_cpa) computes
    # its own, the same
    assert np.array_equal(intruder_features(StateOnly(sim), air, k, kind, 300.0), dense)
    assert np.count_nonzero(fast[sim.present]) > 0 and not fast[~sim.present].any()


def test_present_only_summaries_equal_the_dense_computation(monkeypatch):
    from marl_atc.sim import compact
    from marl_atc.sim.observation import PairBlocks, dense_summary_features, summary_features

    monkeypatch.setattr(compact, "GROUP_PAIRS", 0.0)
    sim = poisson_sim()
    air = sim.config.airspace
    fast = summary_features(sim, air, 300.0)
    dense = dense_summary_features(sim, air, PairBlocks(sim, air, 300.0))
    assert np.array_equal(fast, dense) and np.count_nonzero(fast[sim.present]) > 0


def test_present_only_intruder_features_of_tiny_and_empty_airspaces():
    """Airspaces with no or one aircraft (P = 0 or 1) have no intruders either way."""
    sim = poisson_sim(steps=0)
    air = sim.config.airspace
    for keep in (0, 1):
        sim.present[:] = False
        sim.present[:, 5:5 + keep] = True
        sim.pair_state.forget_derived()          # drop what was derived from the old state
        got = intruder_features(sim, air, 3, "cpa_goal")
        assert got.shape == (8, sim.n_slots, 36) and not got.any()
        assert np.array_equal(got, dense_intruder_features(sim, air, 3, "cpa_goal"))


def test_departed_aircraft_are_observed_alone():
    """``departed`` slots get their own features from their final state and no intruders, and
    nobody sees them as an intruder (the PettingZoo face's final observations)."""
    sim = poisson_sim()
    air = sim.config.airspace
    spec = ObsSpec(n_intruders=6, intruder_features="cpa_goal")
    gone = np.zeros_like(sim.present)
    gone[0, np.flatnonzero(sim.present[0])[:2]] = True
    before = spec.compute(sim)
    sim.state.present &= ~gone                        # as if they had just left
    sim.pair_state.forget_derived()              # drop what was derived from the old state
    obs = spec.compute(sim, departed=gone)
    np.testing.assert_array_equal(obs[gone][:, :9], before[gone][:, :9])
    assert not obs[gone][:, 9:].any()
    np.testing.assert_array_equal(obs[sim.present], observations(
        sim, air, 6, "cpa_goal")[sim.present])
    np.testing.assert_array_equal(obs[sim.present][:, 9:], dense_intruder_features(
        sim, air, 6, "cpa_goal")[sim.present].astype(np.float32))
