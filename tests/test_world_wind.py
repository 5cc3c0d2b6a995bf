"""The world's wind (``WorldConfig.wind_east_mps``, ``wind_north_mps``, ``wind_gust_std_mps``,
``wind_gust_tau_s``; docs/design.md "World options") against slow, obviously-right references:
the ground track is the literal 0.1 s integrator's air track plus wind·t; a uniform wind leaves
every pair's relative geometry (hence C1/C2, LoS and crashes) unchanged; the gust is a
first-order Gauss-Markov process per airspace, deterministic per seed and kept by snapshots and
forks; and the neighbour list stays complete when ground speeds exceed ``speed_max``."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import reference_fly

from marl_atc.sim import BatchedAirspace, SimConfig
from marl_atc.sim.config import WorldConfig
from marl_atc.sim.snapshot import restore, snapshot

DT = 5.0


def config(aircraft, step_limit: int = 40, initial_slots: int = 16, **world) -> SimConfig:
    """A scenario config flying ``aircraft`` (a list of scenario dicts) under ``world``."""
    cfg = SimConfig()
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = aircraft
    cfg.traffic.step_limit = step_limit
    cfg.initial_slots = initial_slots
    for name, value in world.items():
        setattr(cfg.world, name, value)
    cfg.validate()
    return cfg


def aircraft(x=0.0, y=0.0, z=8000.0, h=90.0, s=230.0, t_s=0.0, pair=None) -> dict:
    out = dict(t_s=t_s, x_m=x, y_m=y, z_m=z, heading_deg=h, speed_mps=s, desired_alt_m=z,
               desired_speed_mps=s, desired_heading_deg=h)
    if pair is not None:
        out["pair"] = pair
    return out


def crowd(n: int, seed: int, spread_m: float = 30_000.0) -> list[dict]:
    """``n`` aircraft within ``spread_m`` of the centre (conflicts), plus two head-on pairs at
    one level (crashes within a few steps), all entering at once: far from the border."""
    rng = np.random.default_rng(seed)
    r = spread_m * np.sqrt(rng.uniform(size=n))
    th = rng.uniform(0, 2 * np.pi, n)
    out = [aircraft(float(r[k] * np.sin(th[k])), float(r[k] * np.cos(th[k])),
                    float(7000 + 100 * rng.integers(0, 11)), float(5 * rng.integers(0, 72)),
                    float(215 + 5 * rng.integers(0, 8)), pair=k // 2) for k in range(n)]
    for k, (x0, y0) in enumerate(((5000.0, -8000.0), (-12000.0, 6000.0))):
        out += [aircraft(x0, y0 - 3000.0, 9500.0, 0.0, 230.0, pair=100 + k),
                aircraft(x0, y0 + 3000.0, 9500.0, 180.0, 240.0, pair=100 + k)]
    return out


def actions_of(sim: BatchedAirspace) -> np.ndarray:
    """Actions ``[B, M]`` that depend only on each aircraft's id and the step count; none for
    the head-on pairs of :func:`crowd` (so that they crash)."""
    return np.where(sim.pair_id >= 100, 0, (sim.agent_id * 3 + sim.step_count[:, None]) % 7)


# ------------------------------------------------------------------ single aircraft
MANOEUVRES = {
    "straight": [0] * 24,
    "turning": [6] * 8 + [0] * 4 + [5] * 12,
    "climbing": [1] * 6 + [0] * 3 + [2] * 10 + [3, 3, 4] + [0] * 2,
}
WINDS = [dict(wind_east_mps=20.0), dict(wind_east_mps=-35.0, wind_north_mps=15.0),
         dict(wind_north_mps=-60.0, wind_east_mps=5.0),
         dict(wind_east_mps=10.0, wind_gust_std_mps=8.0, wind_gust_tau_s=60.0)]


@pytest.mark.parametrize("manoeuvre", sorted(MANOEUVRES))
@pytest.mark.parametrize("world", WINDS, ids=lambda w: "-".join(f"{v:g}" for v in w.values()))
def test_single_aircraft_flies_the_reference_air_track_plus_wind(manoeuvre, world):
    """After every step the ground position is the 0.1 s integrator's (air track, from its own
    state) plus Σ w_k·dt, w_k = the uniform wind + the gust the simulator held at the step's
    start; altitude and heading are the air track's (the wind is horizontal)."""
    cfg = config([aircraft(-10_000.0, 5_000.0, 8000.0, 70.0, 230.0)], **world)
    sim = BatchedAirspace(cfg, 1)
    sim.reset(seed=3)
    rx, ry, rz, rh = (float(v[0, 0]) for v in (sim.x_m, sim.y_m, sim.z_m, sim.heading_deg))
    uniform = np.array([cfg.world.wind_east_mps, cfg.world.wind_north_mps])
    for act in MANOEUVRES[manoeuvre]:
        w = uniform + sim.wind_gust_mps[0]
        actions = np.zeros((1, sim.n_slots), np.int64)
        actions[0, 0] = act
        sim.step(actions)
        assert sim.present[0, 0]
        alt_c, spd_c, hdg_c = (float(v[0, 0]) for v in (sim.alt_cmd_m, sim.speed_mps,
                                                         sim.heading_cmd_deg))
        _, rx, ry, rz, rh = reference_fly(rx, ry, rz, rh, spd_c, alt_c, spd_c, hdg_c, DT)[-1]
        rx, ry = rx + w[0] * DT, ry + w[1] * DT
        assert math.hypot(sim.x_m[0, 0] - rx, sim.y_m[0, 0] - ry) < 3.0
        assert abs(sim.z_m[0, 0] - rz) < 1.5
        assert abs((sim.heading_deg[0, 0] - rh + 180) % 360 - 180) < 1e-6
    if cfg.world.wind_gust_std_mps == 0:
        # the decomposition is exact: the calm flight displaced by n·w·dt
        calm = BatchedAirspace(config(cfg.traffic.scenario), 1)
        calm.reset(seed=3)
        for act in MANOEUVRES[manoeuvre]:
            actions = np.zeros((1, calm.n_slots), np.int64)
            actions[0, 0] = act
            calm.step(actions)
        n = len(MANOEUVRES[manoeuvre])
        np.testing.assert_allclose(sim.x_m[0, 0] - calm.x_m[0, 0], n * uniform[0] * DT,
                                   atol=1e-6)
        np.testing.assert_allclose(sim.y_m[0, 0] - calm.y_m[0, 0], n * uniform[1] * DT,
                                   atol=1e-6)
        for name in ("z_m", "heading_deg", "speed_mps", "vz_mps"):
            np.testing.assert_array_equal(getattr(sim, name), getattr(calm, name))


# ------------------------------------------------------------------ pairs under uniform wind
def test_uniform_wind_leaves_pair_geometry_and_counts_unchanged():
    """Far from the border, a uniform wind only translates the whole traffic: every pair's
    relative position, the C1/C2 flags, locks, LoS and crash counts, the crashed partners and
    the generators' draws are those of the calm world, step by step."""
    scenario = crowd(16, 5)
    wind = dict(wind_east_mps=45.0, wind_north_mps=-30.0)
    windy, calm = (BatchedAirspace(config(scenario, **w), 1) for w in (wind, {}))
    for sim in (windy, calm):
        sim.reset(seed=9)
    uniform = np.array([45.0, -30.0])
    for k in range(40):
        windy.step(actions_of(windy))
        calm.step(actions_of(calm))
        p = calm.present
        np.testing.assert_array_equal(windy.present, p)
        for name in ("z_m", "heading_deg", "speed_mps", "in_c1", "in_c2", "lock",
                     "controllable", "los_events", "crash_events", "crash_with", "n_exited",
                     "n_crashed", "los_pairs"):
            np.testing.assert_array_equal(getattr(windy, name), getattr(calm, name),
                                          err_msg=f"step {k}: {name}")
        for axis, name in enumerate(("x_m", "y_m")):
            wv, cv = getattr(windy, name)[p], getattr(calm, name)[p]
            np.testing.assert_allclose(wv - cv, (k + 1) * uniform[axis] * DT, atol=1e-6)
            # relative positions of every pair
            np.testing.assert_allclose(wv[:, None] - wv[None, :], cv[:, None] - cv[None, :],
                                       atol=1e-6)
    assert calm.n_exited[0] == 0                  # the premise: nobody reached the border
    assert calm.crash_events[0] > 0 and calm.los_events[0] > 0
    # a uniform wind draws nothing: both generators are where they were
    assert windy.rngs[0].bit_generator.state == calm.rngs[0].bit_generator.state
    assert not np.any(windy.wind_gust_mps)


def test_a_calm_world_never_touches_the_gust():
    """The default world: the gust stays zero and no random number is drawn for it."""
    sim = BatchedAirspace(config(crowd(6, 1)), 2)
    sim.reset(seed=4)
    for _ in range(5):
        sim.step(actions_of(sim))
    assert sim.wind_gust_mps.shape == (2, 2) and not np.any(sim.wind_gust_mps)


# ------------------------------------------------------------------ the gust process
def idle_config(step_limit: int, **world) -> SimConfig:
    """Airspaces that stay running and empty for ``step_limit`` steps (one aircraft due after
    the step limit), so that only the gust process runs."""
    return config([aircraft(t_s=DT * (step_limit + 10))], step_limit=step_limit, **world)


def gust_series(sim: BatchedAirspace, n_steps: int) -> np.ndarray:
    """``[n_steps + 1, B, 2]`` the gusts after the reset and after every step."""
    out = [sim.wind_gust_mps.copy()]
    for _ in range(n_steps):
        sim.step(np.zeros((sim.n_airspaces, sim.n_slots), np.int64))
        out.append(sim.wind_gust_mps.copy())
    return np.array(out)


def test_gust_has_the_stationary_std_and_lag_one_autocorrelation():
    """Over 100 airspaces × 300 steps, σ = 4 m/s, τ = 25 s (a = exp(−0.2) ≈ 0.819): the sample
    std, mean, lag-1 autocorrelation and east/north correlation within ~6 standard errors; the
    episode starts from the stationary distribution (not from 0)."""
    sigma, tau, b, n = 4.0, 25.0, 100, 300
    sim = BatchedAirspace(idle_config(n + 5, wind_gust_std_mps=sigma, wind_gust_tau_s=tau), b)
    sim.reset(seed=21)
    g = gust_series(sim, n)
    assert not sim.done.any()
    a = math.exp(-DT / tau)
    # the start: stationary (200 values, standard error of the std ≈ 5 %)
    assert abs(g[0].std() / sigma - 1) < 0.3
    n_eff = g.size * (1 - a * a) / (1 + a * a)          # effective samples of the variance
    assert abs(g.std() / sigma - 1) < 6 * math.sqrt(0.5 / n_eff)
    assert abs(g.mean()) < 6 * sigma * math.sqrt((1 + a) / (1 - a) / g.size)
    r1 = np.sum(g[1:] * g[:-1]) / np.sum(g[:-1] ** 2)
    assert abs(r1 - a) < 6 * math.sqrt((1 - a * a) / g[1:].size)
    r_en = np.sum(g[..., 0] * g[..., 1]) / np.sqrt(np.sum(g[..., 0] ** 2) * np.sum(g[..., 1] ** 2))
    assert abs(r_en) < 6 * math.sqrt((1 + a * a) / (1 - a * a) / g[..., 0].size)
    # the exact discretisation at a long correlation time (τ = 600 s: a ≈ 0.9917)
    sim = BatchedAirspace(idle_config(205, wind_gust_std_mps=2.0, wind_gust_tau_s=600.0), b)
    sim.reset(seed=22)
    g = gust_series(sim, 200)
    a = math.exp(-DT / 600.0)
    r1 = np.sum(g[1:] * g[:-1]) / np.sum(g[:-1] ** 2)
    assert abs(r1 - a) < 6 * math.sqrt((1 - a * a) / g[1:].size)


def test_gusts_are_per_airspace_deterministic_per_seed_and_independent_of_the_batch():
    """Same seeds → the same gusts and trajectories, bit for bit; airspace b of a batch flies
    as a one-airspace simulator of its seed; different airspaces blow differently."""
    scenario = crowd(8, 2) + [aircraft(20_000.0, -20_000.0, 7500.0, 300.0, t_s=22.5)]
    cfg = config(scenario, step_limit=30, wind_east_mps=-25.0, wind_gust_std_mps=10.0,
                 wind_gust_tau_s=40.0)
    seeds = [11, 12, 13]

    def run(sim, seeds):
        sim.reset(seeds=seeds)
        out = []
        for _ in range(30):
            sim.step(actions_of(sim))
            out.append({name: getattr(sim, name).copy() for name in
                        ("wind_gust_mps", "x_m", "y_m", "z_m", "present", "los_events",
                         "crash_events", "lock")})
        return out

    batch = run(BatchedAirspace(cfg, 3), seeds)
    again = run(BatchedAirspace(cfg, 3), seeds)
    for got, want in zip(again, batch, strict=True):
        for name in want:
            np.testing.assert_array_equal(got[name], want[name])
    for b, seed in enumerate(seeds):
        single = run(BatchedAirspace(cfg, 1), [seed])
        for got, want in zip(single, batch, strict=True):
            for name in want:
                np.testing.assert_array_equal(got[name][0], want[name][b], err_msg=name)
    gusts = np.array([step["wind_gust_mps"] for step in batch])       # [T, B, 2]
    assert not np.allclose(gusts[:, 0], gusts[:, 1])
    assert batch[-1]["los_events"].sum() > 0      # the uncontrollable rule drew too


def test_snapshot_restore_and_fork_keep_the_gust():
    """A snapshot taken mid-episode holds the gust: the restored simulator continues bit for
    bit; a fork starts from the source's gust."""
    cfg = config(crowd(10, 3), step_limit=40, wind_north_mps=12.0, wind_gust_std_mps=6.0,
                 wind_gust_tau_s=30.0)
    sim = BatchedAirspace(cfg, 2)
    sim.reset(seed=5)
    for _ in range(12):
        sim.step(actions_of(sim))
    snap = snapshot(sim)
    assert np.array_equal(snap["fields"]["wind_gust_mps"]["data"], sim.wind_gust_mps)
    fork = sim.fork(np.array([1, 0, 1]))
    np.testing.assert_array_equal(fork.wind_gust_mps, sim.wind_gust_mps[[1, 0, 1]])
    copy = BatchedAirspace(cfg, 2)
    restore(copy, snap)
    for _ in range(15):
        sim.step(actions_of(sim))
        copy.step(actions_of(copy))
        for name in ("wind_gust_mps", "x_m", "y_m", "z_m", "present", "in_c2", "crash_events"):
            np.testing.assert_array_equal(getattr(copy, name), getattr(sim, name))


class _Hover:
    """An external flight (``sim.step(actions, flight=)``) that leaves every aircraft where
    it is."""

    def fly(self, sim, actions, acting):
        from marl_atc.sim.external import FlownStep

        return FlownStep(sim.x_m.copy(), sim.y_m.copy(), sim.z_m.copy(), sim.heading_deg.copy(),
                         sim.speed_mps.copy(), sim.vz_mps.copy())


def test_an_external_flight_gets_no_wind_but_the_gust_advances():
    """The core adds no wind to an external flight's positions; the gust process runs as in
    the closed-form flight (same generator draws)."""
    cfg = config([aircraft(1000.0, 2000.0)], step_limit=20, wind_east_mps=30.0,
                 wind_gust_std_mps=5.0, wind_gust_tau_s=50.0)
    ext, own = BatchedAirspace(cfg, 1), BatchedAirspace(cfg, 1)
    ext.reset(seed=2)
    own.reset(seed=2)
    for _ in range(10):
        ext.step(np.zeros((1, ext.n_slots), np.int64), flight=_Hover())
        own.step(np.zeros((1, own.n_slots), np.int64))
        np.testing.assert_array_equal(ext.wind_gust_mps, own.wind_gust_mps)
    assert (ext.x_m[0, 0], ext.y_m[0, 0]) == (1000.0, 2000.0)


# ------------------------------------------------------------------ the neighbour list
def plain_c2_pairs(sim: BatchedAirspace) -> set[tuple[int, int, int]]:
    """``(b, id_i, id_j)`` (id_i < id_j) of every pair of present aircraft inside C2, by a
    plain loop over the pairs' distances."""
    air = sim.config.airspace
    out = set()
    for b in range(sim.n_airspaces):
        slots = np.flatnonzero(sim.present[b])
        for i in slots:
            for j in slots:
                if i < j and (math.hypot(sim.x_m[b, j] - sim.x_m[b, i],
                                         sim.y_m[b, j] - sim.y_m[b, i]) < air.c2_radius_m
                              and abs(sim.z_m[b, j] - sim.z_m[b, i]) < air.c2_half_height_m):
                    ids = sorted((int(sim.agent_id[b, i]), int(sim.agent_id[b, j])))
                    out.add((b, *ids))
    return out


def test_neighbour_list_stays_complete_under_strong_wind(monkeypatch):
    """Ground speeds up to ~450 m/s (wind 150 m/s + gusts; speed_max 250 m/s) for 40 steps,
    past several of the list's rebuild periods: the crashes equal those of a simulator whose
    crash check uses the dense distances (no list), and every C2 flag and C2 entry equals a
    plain loop over all pairs' distances."""
    import marl_atc.sim.core as core

    scenario = crowd(24, 7, spread_m=40_000.0)
    cfg = config(scenario, step_limit=40, initial_slots=32, wind_east_mps=150.0,
                 wind_north_mps=-100.0, wind_gust_std_mps=20.0, wind_gust_tau_s=30.0)
    listed = BatchedAirspace(cfg, 2)
    dense = BatchedAirspace(cfg, 2)
    listed.reset(seed=17)
    dense.reset(seed=17)
    real = core.crashes

    def dense_crashes(s, air, c, nl, *args):
        return real(s, air, c, None, *args)

    c2 = plain_c2_pairs(listed)
    entries = np.zeros(2, np.int64)
    for b, *_ in c2:
        entries[b] += 1
    np.testing.assert_array_equal(listed.los_events, entries)
    fastest = 0.0
    for k in range(40):
        x0, y0, before = listed.x_m.copy(), listed.y_m.copy(), listed.present.copy()
        listed.step(actions_of(listed))
        with monkeypatch.context() as mp:
            mp.setattr(core, "crashes", dense_crashes)
            dense.step(actions_of(dense))
        stayed = before & listed.present
        fastest = max(fastest, np.hypot(listed.x_m - x0, listed.y_m - y0)[stayed].max() / DT)
        for name in ("crash_events", "crash_with", "n_crashed", "x_m", "y_m", "present",
                     "los_events"):
            np.testing.assert_array_equal(getattr(listed, name), getattr(dense, name),
                                          err_msg=f"step {k}: {name}")
        now = plain_c2_pairs(listed)
        for b, *_ in now - c2:
            entries[b] += 1
        c2 = now
        np.testing.assert_array_equal(listed.los_events, entries, err_msg=f"step {k}")
        got = {(b, *sorted((int(listed.agent_id[b, i]), int(listed.agent_id[b, j]))))
               for b, i, j in zip(*np.nonzero(listed.in_c2), strict=True) if i < j}
        assert got == now, f"step {k}"
    assert fastest > 1.5 * cfg.airspace.speed_max_mps
    assert listed.crash_events.sum() > 0 and listed.los_events.sum() > 0


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize("name, value", [("wind_east_mps", math.nan),
                                         ("wind_north_mps", math.inf),
                                         ("wind_gust_std_mps", -1.0),
                                         ("wind_gust_tau_s", 0.0)])
def test_bad_wind_values_raise_naming_the_field(name, value):
    cfg = SimConfig(world=WorldConfig(**{name: value}))
    with pytest.raises(ValueError, match=f"world.{name}"):
        cfg.validate()
