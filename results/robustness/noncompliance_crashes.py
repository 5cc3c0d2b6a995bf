"""Which crashes under non-compliance any controller could have avoided.

Flies each controller on 6-hour validation days (seeds 1000-1001) with a fraction of the
aircraft ignoring every command (``world.noncompliant_fraction``), notes each aircraft's
non-compliance flag while it flies, and classes every crash by how many of its two aircraft
obeyed.  The traffic spawns pairs on collision courses, so a pair of two non-compliant aircraft
collides whatever the controller does; a crash with one compliant aircraft is the controller's.

    .venv/bin/python results/robustness/noncompliance_crashes.py --fraction 0.1 mvp \
        results/beyond-teacher/checkpoints/gat-rl_planner_seed0.pt
"""

import argparse
from collections import Counter

import numpy as np

from marl_atc.baselines import make_policy
from marl_atc.evaluation import day_config, fly
from marl_atc.sim.config import WorldConfig
from marl_atc.sim.records import OUTCOME_CRASH


def crash_classes(policy, density: float, fraction: float, seeds: list[int], hours: float
                  ) -> Counter:
    """Crashed aircraft pairs per number of compliant aircraft in the pair (0, 1 or 2)."""
    flags: list[dict[int, bool]] = [{} for _ in seeds]

    def note(sim, res, reward):
        # the flag of every aircraft present after the step (a crashed one was noted before)
        for b, m in zip(*np.nonzero(sim.present), strict=True):
            flags[b][int(sim.agent_id[b, m])] = bool(sim.noncompliant[b, m])

    cfg = day_config(density, hours * 3600.0, world=WorldConfig(noncompliant_fraction=fraction))
    runs = fly(policy, cfg, seeds, compute_nominal=False, on_step=note)
    out = Counter()
    for b, run in enumerate(runs):
        rec = run.records
        crashed = rec[rec["outcome"] == OUTCOME_CRASH]
        for a, partner in zip(crashed["agent_id"], crashed["crash_with"], strict=True):
            if a < partner:              # each crashed pair once
                obey = sum(not flags[b].get(int(x), False) for x in (a, partner))
                out[obey] += 1
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("controllers", nargs="+")
    p.add_argument("--fraction", type=float, default=0.1)
    p.add_argument("--densities", type=float, nargs="+", default=[1.0, 2.0])
    p.add_argument("--seeds", type=int, nargs="+", default=[1000, 1001])
    p.add_argument("--hours", type=float, default=6.0)
    args = p.parse_args()
    print("| controller | density | crashed pairs | both non-compliant | one compliant | "
          "both compliant |")
    print("|---|---|---|---|---|---|")
    for name in args.controllers:
        for d in args.densities:
            c = crash_classes(make_policy(name), d, args.fraction, args.seeds, args.hours)
            print(f"| {make_policy(name).name} | {d:g}x | {sum(c.values())} | {c[0]} | {c[1]} | "
                  f"{c[2]} |", flush=True)


if __name__ == "__main__":
    main()
