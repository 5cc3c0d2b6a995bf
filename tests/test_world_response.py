"""The world's response option (``WorldConfig.response_accel_mps2``, ``response_climb_mps``,
``response_turn_dps``; docs/design.md "World options") against a slow, obviously-right reference:
a plain Python loop that flies one aircraft at the literal 0.1 s tick, moving its speed, heading
and altitude toward their commands by at most rate·tick each, and keeps its own commands.

Checked: speed, climb and turn alone and together, the target reached at the stated time and
never overshot, many aircraft in several airspaces (with slot growth and reuse), the crash check
along the rate-limited track, the ideal world bit for bit, snapshots, forks, config edits,
validation and the configuration faces (Hydra group, evaluation CLI, flat keywords)."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest

from marl_atc.sim import BatchedAirspace, SimConfig
from marl_atc.sim.config import WorldConfig
from marl_atc.sim.dynamics import (
    ResponseMotion,
    fly_step,
    position_at,
    response_fly_step,
)
from marl_atc.sim.snapshot import restore, snapshot

ROOT = Path(__file__).resolve().parents[1]
AIR = SimConfig().airspace
DT = AIR.decision_dt_s
BLUESKY = dict(response_accel_mps2=0.71, response_climb_mps=7.6, response_turn_dps=1.13)
WORLDS = {
    "accel": dict(response_accel_mps2=0.71),
    "climb": dict(response_climb_mps=7.6),
    "turn": dict(response_turn_dps=1.13),
    "bluesky": BLUESKY,
    "fast_accel_slow_climb": dict(response_accel_mps2=3.0, response_climb_mps=2.0),
    "accel_only_fpa_climb": dict(response_accel_mps2=0.2),
}


# ------------------------------------------------------------------ the reference
def wrap180(a: float) -> float:
    a = (a + 180.0) % 360.0 - 180.0
    return 180.0 if a == -180.0 else a


def toward(value: float, target: float, max_step: float) -> float:
    """``value`` moved toward ``target`` by at most ``max_step`` (landing on it, never past)."""
    return value + max(-max_step, min(max_step, target - value))


def reference_step(ac: dict, world: dict, air=AIR, tick_s: float = 0.1) -> list[tuple]:
    """Fly aircraft ``ac`` (a dict: x, y, z, h, v and its commands alt, spd, hdg) one decision
    step tick by tick, in place; returns the samples ``(t, x, y, z, h)`` at every tick.

    Each tick the speed moves toward its command by ≤ a·tick (at once without a limit), the
    heading the shortest way by ≤ r·tick (r = min(airspace rate, world rate)), the altitude by
    ≤ vz_max·tick, vz_max = min(world climb rate, v·sin γ_max at the step's lowest speed); the
    position advances along the tick's mid heading at the horizontal part of its mean speed
    (midpoint rule)."""
    a = world.get("response_accel_mps2", 0.0)
    rate = air.max_turn_rate_dps
    if world.get("response_turn_dps", 0.0) > 0:
        rate = min(rate, world["response_turn_dps"])
    dt = air.decision_dt_s
    if a == 0:
        ac["v"] = ac["spd"]
    v_end = toward(ac["v"], ac["spd"], a * dt) if a > 0 else ac["spd"]
    vz_max = math.sin(math.radians(air.max_flight_path_angle_deg)) * min(ac["v"], v_end)
    if world.get("response_climb_mps", 0.0) > 0:
        vz_max = min(vz_max, world["response_climb_mps"])
    out = [(0.0, ac["x"], ac["y"], ac["z"], ac["h"])]
    for k in range(1, int(round(dt / tick_s)) + 1):
        v_new = toward(ac["v"], ac["spd"], a * tick_s) if a > 0 else ac["spd"]
        turn = max(-rate * tick_s, min(rate * tick_s, wrap180(ac["hdg"] - ac["h"])))
        dz = toward(ac["z"], ac["alt"], vz_max * tick_s) - ac["z"]
        v_mid, h_mid, vz = 0.5 * (ac["v"] + v_new), ac["h"] + 0.5 * turn, dz / tick_s
        vh = math.sqrt(v_mid * v_mid - vz * vz)
        ac["x"] += vh * tick_s * math.sin(math.radians(h_mid))
        ac["y"] += vh * tick_s * math.cos(math.radians(h_mid))
        ac["z"] += dz
        ac["h"] = (ac["h"] + turn) % 360.0
        ac["v"] = v_new
        out.append((k * tick_s, ac["x"], ac["y"], ac["z"], ac["h"]))
    return out


def reference_command(ac: dict, action: int, air=AIR) -> None:
    """Action ``action`` moves the reference's own commands one grid step (docs/model.md §2)."""
    if action in (1, 2):
        ac["alt"] = min(air.alt_max_m, max(air.alt_min_m,
                                           ac["alt"] + air.alt_step_m * (1 if action == 1 else -1)))
    elif action in (3, 4):
        ac["spd"] = min(air.speed_max_mps, max(air.speed_min_mps, ac["spd"]
                                               + air.speed_step_mps * (1 if action == 3 else -1)))
    elif action in (5, 6):
        ac["hdg"] = (ac["hdg"] + air.heading_step_deg * (1 if action == 6 else -1)) % 360.0


# ------------------------------------------------------------------ helpers
def aircraft(x=0.0, y=0.0, z=8000.0, h=90.0, s=230.0, t_s=0.0, pair=None) -> dict:
    out = dict(t_s=t_s, x_m=x, y_m=y, z_m=z, heading_deg=h, speed_mps=s, desired_alt_m=z,
               desired_speed_mps=s, desired_heading_deg=h)
    if pair is not None:
        out["pair"] = pair
    return out


def config(scenario=None, step_limit: int = 60, initial_slots: int = 16, **world) -> SimConfig:
    cfg = SimConfig(initial_slots=initial_slots)
    if scenario is not None:
        cfg.traffic.mode = "scenario"
        cfg.traffic.scenario = scenario
        cfg.traffic.step_limit = step_limit
    for name, value in world.items():
        setattr(cfg.world, name, value)
    cfg.validate()
    return cfg


def one_aircraft_sim(world: dict, **ac) -> BatchedAirspace:
    sim = BatchedAirspace(config([aircraft(**ac)], **world), 1)
    sim.reset(seed=0)
    return sim


def step_one(sim: BatchedAirspace, action: int):
    actions = np.zeros((1, sim.n_slots), np.int64)
    actions[0, 0] = action
    return sim.step(actions)


def speed_command(sim: BatchedAirspace) -> np.ndarray:
    """The speed command ``[B, M]``: its own row under an acceleration limit, else the speed."""
    return sim.speed_cmd_mps[0] if sim.speed_cmd_mps.shape[0] else sim.speed_mps


def state_of(sim: BatchedAirspace, b: int, i: int) -> dict:
    return dict(x=float(sim.x_m[b, i]), y=float(sim.y_m[b, i]), z=float(sim.z_m[b, i]),
                h=float(sim.heading_deg[b, i]), v=float(sim.speed_mps[b, i]),
                alt=float(sim.alt_cmd_m[b, i]), spd=float(speed_command(sim)[b, i]),
                hdg=float(sim.heading_cmd_deg[b, i]))


def assert_matches(sim: BatchedAirspace, b: int, i: int, ref: dict, where: str,
                   tol_m: float = 0.05) -> None:
    """Speed, altitude, heading and commands to rounding, the position to ``tol_m``."""
    assert math.hypot(sim.x_m[b, i] - ref["x"], sim.y_m[b, i] - ref["y"]) < tol_m, where
    assert abs(sim.z_m[b, i] - ref["z"]) < 1e-6, where
    assert abs(wrap180(float(sim.heading_deg[b, i]) - ref["h"])) < 1e-6, where
    assert abs(sim.speed_mps[b, i] - ref["v"]) < 1e-6, where
    assert (sim.alt_cmd_m[b, i], sim.heading_cmd_deg[b, i]) == (ref["alt"], ref["hdg"]), where
    assert speed_command(sim)[b, i] == ref["spd"], where


# ------------------------------------------------------------------ one aircraft
MANOEUVRES = {
    "speed": [3] * 4 + [0] * 3 + [4] * 6 + [0] * 4 + [3, 4, 4] + [0] * 3,
    "climb": [1] * 3 + [0] * 6 + [2] * 8 + [0] * 10 + [1] + [0] * 4,
    "turn": [6] * 8 + [0] * 3 + [5] * 12 + [0] * 2 + [6, 5, 5] + [0] * 2,
    "mixed": [1, 3, 6, 2, 4, 5, 1, 1, 3, 3, 6, 6, 0, 0, 2, 4, 5, 0, 0, 0, 0, 0, 0, 0],
}


@pytest.mark.parametrize("manoeuvre", sorted(MANOEUVRES))
@pytest.mark.parametrize("world", sorted(WORLDS))
def test_one_aircraft_flies_the_tick_reference(manoeuvre, world):
    """A whole episode of one aircraft against the reference, which keeps its own state and
    commands from the start: speed, altitude and heading to rounding; the position within 1 m
    of the literal 0.1 s integrator (whose error is where a phase ends inside a tick: ≈ 3 cm
    for each end of a 30 m/s climb), and within 5 cm of the same loop at 0.01 s (the closed
    form is the limit of the loop)."""
    w = WORLDS[world]
    for tick_s, tol_m in ((0.1, 1.0), (0.01, 0.05)):
        sim = one_aircraft_sim(w, x=-40_000.0, y=10_000.0, h=80.0)
        ref = state_of(sim, 0, 0)
        for k, act in enumerate(MANOEUVRES[manoeuvre]):
            step_one(sim, act)
            reference_command(ref, act)
            reference_step(ref, w, tick_s=tick_s)
            assert sim.present[0, 0]
            assert_matches(sim, 0, 0, ref, f"tick {tick_s} step {k}", tol_m)


def test_speed_climb_and_turn_take_the_stated_time_and_never_overshoot():
    """Under BlueSky's rates: +5 m/s takes 5/0.71 = 7.04 s, +100 m 100/7.6 = 13.2 s, +5° 5/1.13
    = 4.4 s (one action each, from rest); every 0.1 s sample and every step end lies between
    the start and the command, and the command is reached exactly."""
    w = WorldConfig(**BLUESKY)
    cases = {  # action, attribute, start, target, time to reach
        "speed": (3, "speed_mps", 230.0, 235.0, 5.0 / 0.71),
        "climb": (1, "z_m", 8000.0, 8100.0, 100.0 / 7.6),
        "turn": (6, "heading_deg", 90.0, 95.0, 5.0 / 1.13),
    }
    for name, (act, attr, start, target, t_reach) in cases.items():
        sim = one_aircraft_sim(BLUESKY)
        step_one(sim, act)
        values = [float(getattr(sim, attr)[0, 0])]
        for _ in range(4):
            # samples inside the step, from the motion the core flies
            s = sim.state
            m, *_ = response_fly_step(s.x_m, s.y_m, s.z_m, s.heading_deg, s.speed_mps,
                                      s.alt_cmd_m, speed_command(sim), s.heading_cmd_deg,
                                      AIR, w)
            sub = ResponseMotion(**{k: getattr(m, k)[..., None] for k in m.__dataclass_fields__})
            _, _, z, h = position_at(sub, np.linspace(0.0, DT, 51), AIR)
            inside = {"z_m": z[0, 0], "heading_deg": h[0, 0]}.get(attr)
            if inside is not None:
                assert np.all((inside >= start - 1e-9) & (inside <= target + 1e-9)), name
            step_one(sim, 0)
            values.append(float(getattr(sim, attr)[0, 0]))
        values = np.array(values)
        assert np.all(np.diff(values) >= 0) and values.max() == target, (name, values)
        ends = DT * np.arange(1, 6)
        expected = np.where(ends >= t_reach, target,
                            start + (target - start) * ends / t_reach)
        np.testing.assert_allclose(values, expected, atol=1e-9, err_msg=name)
        if name == "climb":      # still climbing at 5 s and 10 s, level at 15 s
            assert sim.vz_mps[0, 0] == 0.0


def test_an_unfinished_climb_reports_its_vertical_rate():
    sim = one_aircraft_sim(BLUESKY)
    step_one(sim, 1)
    assert sim.vz_mps[0, 0] == pytest.approx(7.6)
    assert sim.z_m[0, 0] == pytest.approx(8000.0 + 7.6 * DT)
    step_one(sim, 0)
    step_one(sim, 0)
    assert (sim.vz_mps[0, 0], sim.z_m[0, 0]) == (0.0, 8100.0)


def test_the_speed_command_persists_while_the_speed_lags():
    """Two speed-ups in a row: the command is 240 after two steps, the flown speed 230 + 0.71·10,
    and the aircraft goes on accelerating without further actions until it is reached."""
    sim = one_aircraft_sim(BLUESKY)
    step_one(sim, 3)
    step_one(sim, 3)
    assert sim.speed_cmd_mps[0, 0, 0] == 240.0
    assert sim.speed_mps[0, 0] == pytest.approx(230.0 + 0.71 * 2 * DT)
    for _ in range(2):
        step_one(sim, 0)
    assert sim.speed_mps[0, 0] == 240.0 and sim.speed_cmd_mps[0, 0, 0] == 240.0


# ------------------------------------------------------------------ many aircraft, airspaces
@pytest.mark.parametrize("mode", ["training", "poisson"])
@pytest.mark.parametrize("world", ["bluesky", "accel", "climb"])
def test_every_aircraft_of_several_airspaces_flies_its_reference_step(mode, world):
    """Three airspaces with random actions (slots growing from 4 and reused): after every step,
    each aircraft still present flies the reference's step from its own state at the step's
    start, with the actions that took effect."""
    w = WORLDS[world]
    cfg = config(initial_slots=4, **w)
    cfg.traffic.mode = mode
    if mode == "poisson":
        cfg.traffic.density = 3.0
    sim = BatchedAirspace(cfg, 3)
    sim.reset(seed=11)
    rng = np.random.default_rng(5)
    checked, grew = 0, False
    for k in range(60):
        before = {(b, i): state_of(sim, b, i)
                  for b, i in zip(*np.nonzero(sim.present), strict=True)}
        m0 = sim.n_slots
        res = sim.step(rng.integers(0, 7, sim.present.shape))
        grew |= sim.n_slots != m0
        for (b, i), ref in before.items():
            if not sim.present[b, i] or res.terminated[b, i] or res.spawned[b, i]:
                continue
            reference_command(ref, int(res.applied[b, i]))
            reference_step(ref, w)
            assert_matches(sim, b, i, ref, f"step {k} airspace {b} slot {i}", 0.1)
            checked += 1
        if sim.done.any():
            sim.reset(mask=sim.done)
    assert checked > 300
    assert grew or mode == "training"
    rows = 1 if "response_accel_mps2" in w else 0
    assert sim.speed_cmd_mps.shape == (rows, 3, sim.n_slots)


def test_newcomers_take_their_entry_speed_as_command():
    """A slot reused by a newcomer: its speed command is its entry speed, not the leaver's."""
    scen = [aircraft(x=148_000.0, h=90.0, s=230.0, pair=0),
            aircraft(x=0.0, y=50_000.0, h=0.0, s=220.0, t_s=30.0, pair=1)]
    sim = BatchedAirspace(config(scen, initial_slots=2, **BLUESKY), 1)
    sim.reset(seed=0)
    step_one(sim, 3)                       # leaver speeds up to 235, then exits
    for _ in range(6):
        sim.step(np.zeros((1, sim.n_slots), np.int64))
    new = np.flatnonzero(sim.present[0])
    assert new.size == 1 and sim.speed_mps[0, new[0]] == 220.0
    assert sim.speed_cmd_mps[0, 0, new[0]] == 220.0


# ------------------------------------------------------------------ the crash check
def reference_min_distance(a: dict, b: dict, world: dict, actions: list[tuple[int, int]]
                           ) -> tuple[int | None, float]:
    """Fly two aircraft through the reference step by step; the first step whose 0.1 s
    polyline of relative positions comes within 100 m (segment CPA), and the smallest
    distance."""
    best = math.inf
    for k, (act_a, act_b) in enumerate(actions):
        reference_command(a, act_a)
        reference_command(b, act_b)
        pa, pb = np.array(reference_step(a, world))[:, 1:4], np.array(reference_step(b, world))[
            :, 1:4]
        rel = pb - pa
        r0, dr = rel[:-1], rel[1:] - rel[:-1]
        u = np.clip(-np.sum(r0 * dr, 1) / np.maximum(np.sum(dr * dr, 1), 1e-12), 0.0, 1.0)
        d = np.sqrt(np.sum((r0 + u[:, None] * dr) ** 2, 1)).min()
        best = min(best, d)
        if d < AIR.crash_distance_m:
            return k, best
    return None, best


@pytest.mark.parametrize("world", ["ideal", "bluesky", "climb"])
def test_crash_check_follows_the_rate_limited_track(world):
    """Head-on at one level, 4.6 km apart; one aircraft climbs twice (+200 m): in the ideal
    world the climb (≤ 30 m/s) is done before they meet, at 7.6 m/s it is not, and they crash.
    The core's crashes are the reference's (same step, or none)."""
    w = WORLDS.get(world, {})
    scen = [aircraft(x=-2300.0, h=90.0, pair=0), aircraft(x=2300.0, y=20.0, h=270.0, pair=0)]
    sim = BatchedAirspace(config(scen, **w), 1)
    sim.reset(seed=0)
    a, b = state_of(sim, 0, 0), state_of(sim, 0, 1)
    actions = [(1, 0), (1, 0), (0, 0), (0, 0)]
    crash_step = None
    for k, (act_a, act_b) in enumerate(actions):
        acts = np.zeros((1, sim.n_slots), np.int64)
        acts[0, :2] = act_a, act_b
        if sim.step(acts).crashed[0, :2].all():
            crash_step = k
            break
    ref_step, _ = reference_min_distance(a, b, w, actions)
    assert crash_step == ref_step
    assert (crash_step is None) == (world == "ideal")


def test_crash_sampling_uses_the_response_track_between_ticks():
    """The response motion sampled at any times is the reference's tick by tick (the crash
    check samples it at every tick), for an aircraft turning, climbing and accelerating at
    once."""
    w = dict(response_accel_mps2=0.5, response_climb_mps=5.0, response_turn_dps=1.0)
    world = WorldConfig(**w)
    a = lambda v: np.array([v])  # noqa: E731
    m, *_ = response_fly_step(a(100.0), a(-50.0), a(8000.0), a(350.0), a(220.0), a(8010.0),
                              a(222.0), a(2.0), AIR, world)
    ref = dict(x=100.0, y=-50.0, z=8000.0, h=350.0, v=220.0, alt=8010.0, spd=222.0, hdg=2.0)
    samples = np.array(reference_step(ref, w))
    sub = ResponseMotion(**{k: getattr(m, k)[:, None] for k in m.__dataclass_fields__})
    x, y, z, h = position_at(sub, samples[None, :, 0], AIR)
    assert np.hypot(x[0] - samples[:, 1], y[0] - samples[:, 2]).max() < 0.01
    np.testing.assert_allclose(z[0], samples[:, 3], atol=1e-9)
    np.testing.assert_allclose(((h[0] - samples[:, 4] + 180) % 360) - 180, 0.0, atol=1e-9)
    assert m.max_speed_mps[0] == 222.0


# ------------------------------------------------------------------ the ideal world
def test_limits_that_never_bind_fly_the_ideal_closed_form():
    """The response closed form with limits that never bind (turn at the airspace's own rate,
    climb cap above v·sin γ) is the ideal one (``fly_step``), to rounding, over a random
    batch turning and climbing together."""
    rng = np.random.default_rng(3)
    n = (4, 50)
    x, y = rng.uniform(-1e5, 1e5, n), rng.uniform(-1e5, 1e5, n)
    z, h = rng.uniform(6000, 10000, n), rng.uniform(0, 360, n)
    alt_c = np.clip(z + rng.choice([-300.0, -100.0, 0.0, 100.0, 800.0], n), 6000, 10000)
    spd_c = rng.uniform(215, 250, n)
    hdg_c = (h + rng.choice([-20.0, -5.0, 0.0, 5.0, 15.0], n)) % 360
    world = WorldConfig(response_turn_dps=AIR.max_turn_rate_dps, response_climb_mps=1000.0)
    _, rx, ry, rz, rh, rv, rvz = response_fly_step(x, y, z, h, spd_c - 3.0, alt_c, spd_c, hdg_c,
                                                   AIR, world)
    _, fx, fy, fz, fh, fvz = fly_step(x, y, z, h, alt_c, spd_c, hdg_c, AIR)
    np.testing.assert_allclose(rx, fx, atol=1e-6)
    np.testing.assert_allclose(ry, fy, atol=1e-6)
    np.testing.assert_allclose(rz, fz, atol=1e-9)
    np.testing.assert_allclose(((rh - fh + 180) % 360) - 180, 0.0, atol=1e-9)
    np.testing.assert_array_equal(rv, spd_c)          # no acceleration limit: at its command
    np.testing.assert_allclose(rvz, fvz, atol=1e-12)


def test_the_default_world_keeps_no_speed_command_and_flies_as_before():
    """WorldConfig() is the ideal world: no speed-command row, and a sim whose response
    fields are set to 0 explicitly flies bit for bit as a default one."""
    assert WorldConfig().ideal
    assert not WorldConfig(response_turn_dps=1.0).ideal
    runs = []
    for world in ({}, dict(response_accel_mps2=0.0, response_climb_mps=0.0,
                           response_turn_dps=0.0)):
        sim = BatchedAirspace(config(**world), 2)
        sim.reset(seed=4)
        rng = np.random.default_rng(0)
        for _ in range(40):
            sim.step(rng.integers(0, 7, sim.present.shape))
        assert sim.speed_cmd_mps.shape == (0, 2, sim.n_slots)
        runs.append(sim.state.fbuf.copy())
    np.testing.assert_array_equal(*runs)


# ------------------------------------------------------------------ state: snapshot, fork, edits
def run_random(sim: BatchedAirspace, rng: np.random.Generator, n: int) -> None:
    for _ in range(n):
        sim.step(rng.integers(0, 7, sim.present.shape))
        if sim.done.any():
            sim.reset(mask=sim.done)


def test_snapshot_mid_episode_carries_the_speed_commands():
    cfg = config(**BLUESKY)
    sim = BatchedAirspace(cfg, 2)
    sim.reset(seed=1)
    run_random(sim, np.random.default_rng(0), 20)
    assert np.any(sim.speed_cmd_mps[0][sim.present] != sim.speed_mps[sim.present])
    snap = snapshot(sim)
    assert snap["fields"]["speed_cmd_mps"]["data"].shape == (1, 2, sim.n_slots)
    copy_ = BatchedAirspace(copy.deepcopy(cfg), 2)
    restore(copy_, snap)
    run_random(sim, np.random.default_rng(7), 30)
    run_random(copy_, np.random.default_rng(7), 30)
    np.testing.assert_array_equal(sim.state.fbuf, copy_.state.fbuf)
    np.testing.assert_array_equal(sim.speed_cmd_mps, copy_.speed_cmd_mps)


def test_a_snapshot_saved_before_the_option_restores_without_speed_commands():
    sim = BatchedAirspace(SimConfig(), 2)
    sim.reset(seed=0)
    run_random(sim, np.random.default_rng(0), 5)
    snap = snapshot(sim)
    old = {**snap, "fields": {k: v for k, v in snap["fields"].items() if k != "speed_cmd_mps"}}
    other = BatchedAirspace(SimConfig(), 2)
    restore(other, old)
    assert other.speed_cmd_mps.shape == (0, 2, sim.n_slots)
    run_random(sim, np.random.default_rng(1), 10)
    run_random(other, np.random.default_rng(1), 10)
    np.testing.assert_array_equal(sim.state.fbuf, other.state.fbuf)
    # restored into a world with the limit, the speeds become the commands and it flies on
    limited = BatchedAirspace(config(**BLUESKY), 2)
    restore(limited, old)
    limited.step(np.zeros(limited.present.shape, np.int64))
    assert limited.speed_cmd_mps.shape == (1, 2, limited.n_slots)


def test_fork_copies_the_speed_commands():
    sim = BatchedAirspace(config(**BLUESKY), 3)
    sim.reset(seed=2)
    run_random(sim, np.random.default_rng(0), 12)
    fork = sim.fork(np.array([2, 0]))
    np.testing.assert_array_equal(fork.speed_cmd_mps, sim.speed_cmd_mps[:, [2, 0]])
    again = sim.fork(np.array([1, 1]), out=fork)
    np.testing.assert_array_equal(again.speed_cmd_mps, sim.speed_cmd_mps[:, [1, 1]])


def test_editing_the_limit_between_steps():
    """Switched on mid-episode, the flown speeds become the commands; switched off, each speed
    jumps to its kept command (as in the ideal world)."""
    sim = one_aircraft_sim({})
    step_one(sim, 3)
    assert sim.speed_mps[0, 0] == 235.0
    sim.config.world.response_accel_mps2 = 0.71
    step_one(sim, 3)
    assert sim.speed_cmd_mps[0, 0, 0] == 240.0
    assert sim.speed_mps[0, 0] == pytest.approx(235.0 + 0.71 * DT)
    sim.config.world.response_accel_mps2 = 0.0
    step_one(sim, 0)
    assert sim.speed_mps[0, 0] == 240.0 and sim.speed_cmd_mps.shape[0] == 0


# ------------------------------------------------------------------ validation and plumbing
@pytest.mark.parametrize("field", ["response_accel_mps2", "response_climb_mps",
                                   "response_turn_dps"])
@pytest.mark.parametrize("value", [-0.5, float("nan"), float("inf"), "fast"])
def test_bad_values_name_the_field(field, value):
    cfg = SimConfig()
    setattr(cfg.world, field, value)
    with pytest.raises(ValueError, match=f"world.{field}"):
        BatchedAirspace(cfg, 1)


def test_hydra_group_composes_for_training():
    from hydra import compose, initialize_config_dir

    from marl_atc.training.config import register_configs, train_config_from_hydra

    register_configs()

    def compose_train(*overrides):
        with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
            cfg = compose("train", overrides=["run_dir=/tmp/unused", *overrides])
        return train_config_from_hydra(cfg)

    assert compose_train("world=bluesky_response").sim.world == WorldConfig(**BLUESKY)
    cfg = compose_train("world=bluesky_response", "sim.world.command_delay_steps=1")
    assert cfg.sim.world == WorldConfig(command_delay_steps=1, **BLUESKY)
    with pytest.raises(ValueError, match="world.response_turn_dps"):
        compose_train("sim.world.response_turn_dps=-1")


def test_evaluation_cli_takes_the_fields_and_records_them(tmp_path):
    from hydra import compose, initialize_config_dir
    from hydra.errors import ConfigCompositionException
    from omegaconf import OmegaConf

    from marl_atc.evaluation.config import register_configs
    from marl_atc.evaluation.runner import run_evaluation

    register_configs()
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = OmegaConf.to_object(compose("evaluate", overrides=[
            f"world.{k}={v}" for k, v in BLUESKY.items()]))
        with pytest.raises(ConfigCompositionException):
            compose("evaluate", overrides=["world.response_accel=0.7"])
    assert cfg.world == WorldConfig(**BLUESKY)
    cfg.baselines, cfg.densities, cfg.seeds = ["nominal"], [1.0], [0]
    cfg.duration_s, cfg.out_dir, cfg.progress, cfg.plots = 300.0, str(tmp_path), False, False
    out = run_evaluation(cfg, log=lambda _m: None)
    assert "response_accel_mps2=0.71" in (out / "summary.md").read_text()


def test_flat_keywords_reach_the_response_fields():
    from marl_atc.env import parallel_env

    env = parallel_env(response_accel_mps2=0.71, response_turn_dps=1.13)
    assert env.sim.config.world == WorldConfig(response_accel_mps2=0.71, response_turn_dps=1.13)
    env.reset(seed=0)
    assert env.sim.speed_cmd_mps.shape[0] == 1
