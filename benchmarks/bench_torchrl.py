"""TorchRL env: frames per second of ``AirspaceGraphEnv(config, n_airspaces=B)``.

A frame is one airspace-step (TorchRL's count: ``B`` frames per batched ``env.step``).  Random
masked actions are written into the TensorDict outside the clock; ``env.step`` and
``step_mdp`` (what a collector does between steps, auto-reset of finished airspaces included via
``env.step_and_maybe_reset``) are timed.  Aircraft-steps/s (present aircraft) are given beside.
"""

from __future__ import annotations

import time

from common import Result, skipped, try_import

SECTION = "torchrl"


def measure(b: int, steps: int, warmup: int, seed: int = 0) -> tuple[float, float, dict]:
    import torch

    from marl_atc.rl import ACTION_KEY, MASK_KEY, AirspaceGraphEnv
    from marl_atc.sim import SimConfig

    env = AirspaceGraphEnv(SimConfig(), n_airspaces=b, seed=seed)
    td = env.reset()
    gen = torch.Generator().manual_seed(seed)
    m = env.n_slots
    cpu = wall = 0.0
    aircraft = 0
    for k in range(warmup + steps):
        td.set(ACTION_KEY, torch.randint(0, 7, (b, m), generator=gen))
        timed = k >= warmup
        if timed:
            aircraft += int(td.get(MASK_KEY).sum())
            c0, w0 = time.process_time(), time.perf_counter()
        _, td = env.step_and_maybe_reset(td)
        if timed:
            cpu += time.process_time() - c0
            wall += time.perf_counter() - w0
    env.close()
    return cpu, wall, {"aircraft_steps": aircraft, "slots": m}


def run(quick: bool) -> list[Result]:
    mod, why = try_import("marl_atc.rl")
    if mod is None:
        return [skipped(SECTION, "TorchRL frames/s", f"marl_atc.rl not importable ({why})")]
    results = []
    for b in (16, 64):
        steps = (80 if quick else 300) if b == 64 else (120 if quick else 400)
        name = f"TorchRL env frames/s B={b}"
        try:
            cpu, wall, info = measure(b, steps, warmup=10 if quick else 50)
        except Exception as exc:  # noqa: BLE001
            results.append(skipped(SECTION, name, f"{type(exc).__name__}: {exc}"))
            continue
        frames = b * steps
        results.append(Result(
            section=SECTION, name=name, value=frames / cpu, unit="frames/s", cpu_s=cpu,
            wall_s=wall, value_wall=frames / wall,
            note=f"{info['aircraft_steps'] / cpu:,.0f} aircraft-steps/s; "
                 f"{1e3 * cpu / steps:.2f} ms CPU per batched step; M = {info['slots']} slots",
            settings={"n_airspaces": b, "steps": steps, "traffic": "training",
                      "policy": "random", "n_intruders": 0}))
    return results
