"""Why aircraft exit away from their desired state, per policy, on the same evaluation days.

    python eval/exit_causes.py mvp mvp_goalhold \
        results/learned-control/checkpoints/gat-rl_goalhold_inside16m_seed0.pt
    python eval/exit_causes.py nominal --hours 24 --seeds 0 1 2 3 4 --density 1.5

Prints one line per policy: the exits, the wrong ones (% correct), which dimension missed
(altitude, speed, heading; one exit may miss several), how many had a loss of separation, and
the median time in the sector of wrong and correct exits with the count of wrong exits shorter
than ``--short-s`` (``marl_atc.evaluation.exit_causes``).  A policy is a baseline name or a
checkpoint path, as in ``eval/evaluate.py``.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from marl_atc.baselines import make_policy
from marl_atc.evaluation.exit_causes import exit_causes
from marl_atc.evaluation.protocol import day_config, fly


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policies", nargs="+", help="baseline names or checkpoint paths")
    parser.add_argument("--hours", type=float, default=6.0, help="length of each day (h)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--density", type=float, default=1.0)
    parser.add_argument("--short-s", type=float, default=600.0,
                        help="a wrong exit shorter than this (s in the sector) counts as short")
    args = parser.parse_args(argv)
    if args.hours <= 0 or args.density <= 0:
        parser.error("--hours and --density must be > 0")
    try:
        policies = [(name, make_policy(name)) for name in args.policies]
    except (ValueError, FileNotFoundError) as err:
        parser.error(str(err))
    cfg = day_config(args.density, args.hours * 3600.0)
    for name, policy in policies:
        runs = fly(policy, cfg, args.seeds, compute_nominal=False)
        c = exit_causes(np.concatenate([r.records for r in runs]), cfg.airspace, args.short_s)
        print(f"{name}: {c.n_exits} exits, {c.n_wrong} wrong ({c.correct_pct:.1f} % correct); "
              f"missed altitude {c.wrong_alt}, speed {c.wrong_speed}, heading {c.wrong_heading}; "
              f"with a loss of separation {c.wrong_with_conflict}; time in sector (median) "
              f"wrong {c.wrong_flight_median_s:.0f} s, correct {c.correct_flight_median_s:.0f} s; "
              f"wrong and shorter than {args.short_s:.0f} s: {c.wrong_short}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
