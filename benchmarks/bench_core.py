"""Simulation core: aircraft-decision-steps (5 s) per second, and the 24-hour single airspace.

* Throughput at B ∈ {1, 16, 64, 256} airspaces of training traffic (≤ 10 aircraft at once, 30 per
  episode, random actions, finished airspaces reset in place, as a training collector does).
  One "aircraft-step" is one present aircraft advanced by one 5 s decision step; the count is
  taken from ``sim.present`` before every step, so it is the real occupancy (≈ 8.6 on average:
  episodes start and end with fewer aircraft).  Random actions are drawn before the clock
  starts, so only ``BatchedAirspace.step``/``reset`` are timed.
* The 24-hour day: one airspace of Poisson traffic at 1× (17 280 steps, slots growing to
  32–64), under the random and the no-action policy.  ``--quick`` flies the first 4 h and
  scales by 6 (marked in the note).
"""

from __future__ import annotations

import numpy as np
from common import (
    BLUESKY_AIRCRAFT_STEPS_PER_S,
    Result,
    Timer,
    best_of,
    check_target,
    ratio_text,
)

from marl_atc.sim import BatchedAirspace, SimConfig

SECTION = "core"


def throughput(b: int, steps: int, seed: int = 0) -> tuple[float, float, dict]:
    """``(cpu_s, wall_s, info)`` of ``steps`` batched steps of ``b`` training airspaces."""
    sim = BatchedAirspace(SimConfig(), n_airspaces=b)
    sim.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, 7, size=(steps, b, 64))
    for t in range(min(50, steps)):           # warm up into steady traffic (not timed)
        sim.step(actions[t, :, :sim.n_slots])
        if sim.done.any():
            sim.reset(mask=sim.done)
    n_aircraft = 0
    with Timer() as t:
        for k in range(steps):
            n_aircraft += int(np.count_nonzero(sim.present))
            sim.step(actions[k, :, :sim.n_slots])
            if sim.done.any():
                sim.reset(mask=sim.done)
    return t.cpu, t.wall, {"aircraft_steps": n_aircraft, "steps": steps,
                           "mean_aircraft": n_aircraft / (steps * b)}


def day(policy: str, hours: float, seed: int = 0) -> tuple[float, float, dict]:
    """``(cpu_s, wall_s, info)`` of one airspace's Poisson day (``hours`` long) at 1×."""
    cfg = SimConfig()
    cfg.traffic.mode = "poisson"
    cfg.traffic.duration_s = hours * 3600.0
    sim = BatchedAirspace(cfg, n_airspaces=1)
    n_steps = cfg.step_limit
    rng = np.random.default_rng(seed)
    actions = (rng.integers(0, 7, size=(n_steps, 1, 256)) if policy == "random"
               else np.zeros((n_steps, 1, 256), np.int64))
    n_aircraft = 0
    with Timer() as t:
        sim.reset(seed=seed)
        k = 0
        while not sim.done.all():
            n_aircraft += int(np.count_nonzero(sim.present))
            sim.step(actions[k, :, :sim.n_slots])
            k += 1
    return t.cpu, t.wall, {"steps": k, "aircraft_steps": n_aircraft, "slots": sim.n_slots,
                           "crash_events": int(sim.crash_events[0])}


def run(quick: bool) -> list[Result]:
    results = []
    sizes = {1: 800, 16: 400, 64: 300, 256: 80} if quick else {1: 3000, 16: 1000, 64: 600,
                                                               256: 200}
    repeats = 3
    for b, steps in sizes.items():
        cpu, wall, info = best_of(repeats, lambda b=b, steps=steps: throughput(b, steps))
        rate = info["aircraft_steps"] / cpu
        target, met = check_target("core_b64", rate) if b == 64 else (None, None)
        results.append(Result(
            section=SECTION, name=f"core throughput B={b}", value=rate, unit="aircraft-steps/s",
            cpu_s=cpu, wall_s=wall, value_wall=info["aircraft_steps"] / wall, target=target,
            target_met=met,
            reference=ratio_text(rate, BLUESKY_AIRCRAFT_STEPS_PER_S,
                                 "BlueSky (700 aircraft-steps/s)"),
            note=f"{1e3 * cpu / steps:.3f} ms CPU per batched step, "
                 f"{info['mean_aircraft']:.1f} aircraft per airspace",
            settings={"n_airspaces": b, "steps": steps, "repeats": repeats,
                      "traffic": "training", "policy": "random"}))
    hours = 4.0 if quick else 24.0
    for policy in ("random", "noop"):
        cpu, wall, info = best_of(1 if quick else 2, lambda p=policy: day(p, hours))
        scale = 24.0 / hours
        value = cpu * scale
        target, met = check_target("core_day_b1", value)
        results.append(Result(
            section=SECTION, name=f"24-h day B=1 ({policy})", value=value, unit="s (CPU)",
            cpu_s=cpu, wall_s=wall, value_wall=wall * scale, target=target, target_met=met,
            reference=ratio_text(info["aircraft_steps"] * scale / value,
                                 BLUESKY_AIRCRAFT_STEPS_PER_S, "BlueSky aircraft-steps/s"),
            note=(f"{info['steps']} steps flown, {1e6 * cpu / info['steps']:.0f} µs CPU/step, "
                  f"{info['slots']} slots, {info['crash_events']} crashes"
                  + (f"; first {hours:g} h scaled x{scale:g}" if scale != 1 else "")),
            settings={"n_airspaces": 1, "traffic": "poisson 1x", "hours_flown": hours,
                      "policy": policy}))
    return results
