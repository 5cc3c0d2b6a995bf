"""Screen controllers cheaply on short validation days: one line per controller, with its wall time.

    python eval/screen.py --density 2 --hours 2 --seeds 1000,1001,1002 mvp mvp_goalhold_inside \
        planner 'planner{"horizon_s": 180}' results/learned-control/checkpoints/x.pt

Each controller is a baseline name, a checkpoint path, or ``planner`` followed by a JSON object
of ``PlannerConfig`` fields.  The line gives the *mean* over the days of % conflicts solved,
LoS/h, crashes, % correct exits, delay and extra maneuvers (a screen, not the protocol's
median/IQR: use ``eval/evaluate.py`` for tables), the planner's work counters, and the wall
time of the flight.  Screens decide on validation days (seeds ≥ 1000 by this project's
convention, the default here); the test days 0–4 are for the reported tables only.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from marl_atc.baselines import PlannerConfig, make_planner, make_policy
from marl_atc.evaluation.metrics import all_metrics
from marl_atc.evaluation.protocol import day_config, fly

KEYS = ("conflicts_solved_pct", "los_per_hour", "crashes", "correct_exit_pct", "avg_delay_s",
        "avg_extra_maneuvers")


def build(spec: str):
    """The controller of ``spec`` (module docstring); raises ``ValueError`` on a bad one."""
    if spec.startswith("planner{"):
        try:
            fields = json.loads(spec[len("planner"):])
        except json.JSONDecodeError as err:
            raise ValueError(f"{spec!r}: the planner's settings are not JSON ({err})") from err
        try:
            cfg = PlannerConfig(**fields)
        except TypeError as err:
            raise ValueError(f"{spec!r}: {err}") from err
        return make_planner(cfg)
    return make_policy(spec)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("controllers", nargs="+")
    ap.add_argument("--density", type=float, default=1.0)
    ap.add_argument("--hours", type=float, default=2.0)
    ap.add_argument("--seeds", default="1000,1001,1002",
                    help="comma-separated evaluation seeds (default: validation days)")
    args = ap.parse_args(argv)
    try:
        args.seeds = [int(s) for s in args.seeds.split(",")]
    except ValueError:
        ap.error(f"--seeds must be comma-separated integers, got {args.seeds!r}")
    if not (np.isfinite(args.density) and args.density > 0):
        ap.error(f"--density must be positive, got {args.density}")
    if not (np.isfinite(args.hours) and args.hours > 0):
        ap.error(f"--hours must be positive, got {args.hours}")
    try:
        policies = [(spec, build(spec)) for spec in args.controllers]
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    cfg = day_config(args.density, args.hours * 3600.0)
    for spec, policy in policies:
        t0 = time.perf_counter()
        runs = fly(policy, cfg, args.seeds)
        wall = time.perf_counter() - t0
        metrics = [all_metrics(r) for r in runs]
        means = {k: round(float(np.mean([m[k] for m in metrics])), 2) for k in KEYS}
        stats = policy.stats.as_dict() if hasattr(policy, "stats") else {}
        print(f"{args.density:g}x {args.hours:g}h seeds={args.seeds} {spec} wall={wall:.1f}s "
              f"{means} {stats}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
