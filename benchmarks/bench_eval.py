"""Evaluation: one 24-hour 1× day flown by a GAT policy, and a batched 25-run cell.

The policy is an untrained ``GraphNet`` actor (``marl_atc.models.make_actor_net``, GAT, seeded)
wrapped in ``marl_atc.baselines.learned.LearnedPolicy`` (greedy), flown with
``marl_atc.evaluation.fly`` on ``day_config(1.0)`` — Poisson traffic, IPR prediction on, nominal
crossing times computed at the end — exactly what an evaluation run costs.  The cell is 5
checkpoints × 5 seeds in one batch of 25 airspaces (``GroupedPolicy``), as the evaluation runner
flies a learned (method, density) cell.  ``--quick`` flies the first 2 h (single day) and
0.5 h (cell) and scales by the number of steps (the first hour is below steady occupancy, so
this slightly underestimates); the note says so.
"""

from __future__ import annotations

from common import Result, Timer, check_target, skipped, try_import

SECTION = "evaluation"


def _policy(tag: int = 0):
    import torch

    from marl_atc.baselines.learned import LearnedPolicy
    from marl_atc.models import make_actor_net
    from marl_atc.sim import ObsSpec

    torch.manual_seed(tag)
    obs = ObsSpec()
    return LearnedPolicy(make_actor_net(obs.dim, "gat"), obs, tag=tag)


def single_day(hours: float, seed: int = 0) -> tuple[float, float, dict]:
    from marl_atc.evaluation import day_config, fly

    policy = _policy()
    cfg = day_config(1.0, duration_s=hours * 3600.0)
    with Timer() as t:
        runs = fly(policy, cfg, [seed])
    return t.cpu, t.wall, {"steps": int(runs[0].duration_s / cfg.airspace.decision_dt_s),
                           "mean_aircraft": float(runs[0].present_counts.mean())}


def cell(hours: float) -> tuple[float, float, dict]:
    from marl_atc.baselines.learned import GroupedPolicy
    from marl_atc.evaluation import day_config, fly

    policies = [_policy(tag=k) for k in range(5)]
    grouped = GroupedPolicy(policies, [list(range(5 * k, 5 * k + 5)) for k in range(5)])
    cfg = day_config(1.0, duration_s=hours * 3600.0)
    seeds = [s for _ in range(5) for s in range(5)]
    with Timer() as t:
        runs = fly(grouped, cfg, seeds)
    return t.cpu, t.wall, {"mean_aircraft": float(sum(r.present_counts.mean() for r in runs)
                                                  / len(runs))}


def _timed_day(name: str, flight, hours: float, target_key: str, note, settings: dict
               ) -> Result:
    """Fly ``flight(hours)`` → ``(cpu, wall, info)`` and report it scaled to 24 h;
    ``note(cpu, info)`` gives the note's first part.  A failure becomes a skipped row naming
    the exception."""
    try:
        cpu, wall, info = flight(hours)
    except Exception as exc:  # noqa: BLE001
        return skipped(SECTION, name, f"{type(exc).__name__}: {exc}")
    scale = 24.0 / hours
    target, met = check_target(target_key, cpu * scale)
    return Result(
        section=SECTION, name=name, value=cpu * scale, unit="s (CPU)", cpu_s=cpu,
        wall_s=wall, value_wall=wall * scale, target=target, target_met=met,
        note=note(cpu, info) + (f"; first {hours:g} h scaled x{scale:g}" if scale != 1 else ""),
        settings={"layer": "gat", "density": 1.0, "hours_flown": hours, **settings})


def run(quick: bool) -> list[Result]:
    missing = [m for m in ("marl_atc.evaluation", "marl_atc.baselines.learned", "marl_atc.models")
               if try_import(m)[0] is None]
    if missing:
        return [skipped(SECTION, "evaluation", f"not importable: {', '.join(missing)}")]
    return [
        _timed_day("24-h 1x day, GAT policy (B=1)", single_day, 2.0 if quick else 24.0,
                   "eval_day_gat",
                   lambda cpu, info: (f"{1e3 * cpu / info['steps']:.2f} ms CPU per step, "
                                      f"{info['mean_aircraft']:.1f} aircraft on average"),
                   {"policy": "untrained GraphNet, greedy", "n_intruders": 0}),
        _timed_day("25-run cell (5 nets x 5 seeds, one batch)", cell, 0.5 if quick else 24.0,
                   "eval_cell_25",
                   lambda cpu, info: (f"{info['mean_aircraft']:.1f} aircraft per airspace "
                                      "on average"),
                   {"n_airspaces": 25, "policy": "5 untrained GraphNets, greedy"}),
    ]
