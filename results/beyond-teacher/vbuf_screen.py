"""The vertical detection buffer of MVP and of the teacher, screened on validation days.

Flies ``mvp`` and ``mvp_goalhold_inside`` with ``MVPConfig.detect_buffer_z_m`` = 0, 100 and 200 m
on 6-hour validation days (seeds 1000-1004) at 1x, 2x and 3x, and prints the mean over the days
of % solved, LoS/h, % correct exits, extra maneuvers, crashes and delay (docs/variants.md round
15 §2, which chose 200 m for ``mvp_vbuf`` and ``mvp_goalhold_inside_vbuf``).

    .venv/bin/python results/beyond-teacher/vbuf_screen.py      # about 8 minutes here
"""

import numpy as np

from marl_atc.baselines.mvp import MVPConfig, MVPPolicy
from marl_atc.baselines.mvp_hold import MVPHoldPolicy
from marl_atc.evaluation import day_config, fly
from marl_atc.evaluation.metrics import all_metrics

METRICS = ("conflicts_solved_pct", "los_per_hour", "correct_exit_pct", "avg_extra_maneuvers",
           "crashes", "avg_delay_s")
SEEDS = [1000, 1001, 1002, 1003, 1004]


def rule(name: str, buffer_z_m: float):
    """MVP or the teacher (``mvp_goalhold_inside``) detecting with ``buffer_z_m``."""
    if name == "mvp":
        return MVPPolicy(MVPConfig(detect_buffer_z_m=buffer_z_m))
    return MVPHoldPolicy(MVPConfig(inside_only=True, detect_buffer_z_m=buffer_z_m), 1.5, "goal")


def main() -> None:
    print("| density | rule | buffer m | " + " | ".join(METRICS) + " |")
    print("|---|---|---|" + "---|" * len(METRICS))
    for density in (1.0, 2.0, 3.0):
        for name in ("mvp_goalhold_inside", "mvp"):
            for buffer_z_m in (0.0, 100.0, 200.0):
                runs = fly(rule(name, buffer_z_m), day_config(density, 6 * 3600.0), SEEDS)
                m = [all_metrics(r) for r in runs]
                print(f"| {density:g}x | {name} | {buffer_z_m:g} | "
                      + " | ".join(f"{np.mean([x[k] for x in m]):.2f}" for k in METRICS) + " |",
                      flush=True)


if __name__ == "__main__":
    main()
