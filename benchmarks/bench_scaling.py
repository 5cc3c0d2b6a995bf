"""Cost of one decision step against the number of aircraft in one airspace.

A scenario (``traffic.mode = "scenario"``) places N aircraft uniformly inside an 80 km disc
(random grid headings, speeds and flight levels, desired state = a random grid state), with a long
step limit; one airspace (B = 1) flies random actions for 60 steps (5 min: some aircraft leave
or crash, so the mean present count is reported and used).  The exponent of ``cost ∝ N^p`` is
fitted on log-log of the cost against the mean present count.  The
neighbour list makes the pair work scale with the pairs within ~50 km, not with all N² pairs;
the per-step constant (NumPy call overhead) dominates at small N.
"""

from __future__ import annotations

import numpy as np
from common import Result, Timer, best_of

from marl_atc.sim import BatchedAirspace, SimConfig

SECTION = "scaling"


def scenario(n: int, seed: int = 0, radius_m: float = 80_000.0) -> list[dict]:
    rng = np.random.default_rng(seed)
    r = radius_m * np.sqrt(rng.uniform(size=n))
    th = rng.uniform(0.0, 2.0 * np.pi, n)
    out = []
    for k in range(n):
        out.append({"x_m": float(r[k] * np.sin(th[k])), "y_m": float(r[k] * np.cos(th[k])),
                    "z_m": float(6000 + 100 * rng.integers(0, 41)),
                    "heading_deg": float(5 * rng.integers(0, 72)),
                    "speed_mps": float(215 + 5 * rng.integers(0, 8)),
                    "desired_alt_m": float(6000 + 100 * rng.integers(0, 41)),
                    "desired_speed_mps": float(215 + 5 * rng.integers(0, 8)),
                    "desired_heading_deg": float(5 * rng.integers(0, 72)), "pair": k // 2})
    return out


def cost(n: int, steps: int, seed: int = 0) -> tuple[float, float, dict]:
    cfg = SimConfig(initial_slots=max(2, n))
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = scenario(n, seed)
    cfg.traffic.step_limit = 100_000
    sim = BatchedAirspace(cfg, n_airspaces=1)
    sim.reset(seed=seed)
    actions = np.random.default_rng(seed).integers(0, 7, size=(steps, 1, sim.n_slots))
    present = 0
    with Timer() as t:
        for k in range(steps):
            present += int(np.count_nonzero(sim.present))
            sim.step(actions[k])
    return t.cpu, t.wall, {"mean_present": present / steps}


def run(quick: bool) -> list[Result]:
    sizes = (10, 25, 50, 100, 200)
    steps = 60
    repeats = 2 if quick else 3
    per_step = {}
    present = {}
    results = []
    for n in sizes:
        cpu, wall, info = best_of(repeats, lambda n=n: cost(n, steps))
        per_step[n] = cpu / steps
        present[n] = info["mean_present"]
        results.append(Result(
            section=SECTION, name=f"step cost N={n}", value=1e3 * cpu / steps, unit="ms/step",
            cpu_s=cpu, wall_s=wall, value_wall=1e3 * wall / steps,
            note=f"{info['mean_present']:.0f} present on average, "
                 f"{info['mean_present'] * steps / cpu:,.0f} aircraft-steps/s",
            settings={"n_aircraft": n, "steps": steps, "repeats": repeats, "n_airspaces": 1,
                      "traffic": "scenario, 80 km disc", "policy": "random"}))
    ns = np.array([present[n] for n in sizes], float)
    cs = np.array([per_step[n] for n in sizes])
    p_all = float(np.polyfit(np.log(ns), np.log(cs), 1)[0])
    p_big = float(np.polyfit(np.log(ns[-3:]), np.log(cs[-3:]), 1)[0])
    results.append(Result(
        section=SECTION, name="fitted exponent p (cost ∝ N^p)", value=p_all, unit="",
        note=f"against the mean present count; all sizes: p = {p_all:.2f}; the three largest "
             f"only: p = {p_big:.2f} (0 = per-step overhead, 1 = linear in aircraft, 2 = all "
             "pairs)",
        settings={"sizes": list(sizes), "steps": steps}))
    return results
