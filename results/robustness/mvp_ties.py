"""Why MVP gains under surveillance noise: pairs exactly H_C2 apart, not robustness (README).

Flies MVP on 2-hour 2× validation days (seeds 1000-1001) in the ideal world with other
settings (margin, lookahead, tie-break, a vertical buffer in the detection) and under each
surveillance-noise component alone, at the screen's strength and at strengths too small to
change any geometry (0.01 m, 1 µm, 0.01 m/s), and prints the mean over the days of % solved,
LoS/h, % correct exits and extra maneuvers.

    .venv/bin/python results/robustness/mvp_ties.py            # about 3 minutes here
"""

import numpy as np

from marl_atc.baselines.mvp import MVPConfig, MVPPolicy
from marl_atc.baselines.surveillance import SurveillanceConfig, with_surveillance
from marl_atc.evaluation import day_config, fly
from marl_atc.evaluation.metrics import all_metrics

METRICS = ("conflicts_solved_pct", "los_per_hour", "correct_exit_pct", "avg_extra_maneuvers")


def noisy(**kw) -> MVPPolicy:
    """MVP seeing the others through the surveillance setting ``kw``."""
    return with_surveillance(MVPPolicy(), SurveillanceConfig(**kw))


CASES = {
    "mvp (ideal world)": lambda: MVPPolicy(),
    "margin 1.2": lambda: MVPPolicy(MVPConfig(margin=1.2)),
    "margin 1.5": lambda: MVPPolicy(MVPConfig(margin=1.5)),
    "lookahead 600 s": lambda: MVPPolicy(MVPConfig(lookahead_s=600.0)),
    "tie-break by position": lambda: MVPPolicy(MVPConfig(tie_break="position")),
    "detection buffer 1 mm": lambda: MVPPolicy(MVPConfig(detect_buffer_z_m=1e-3)),
    "detection buffer 200 m (mvp_vbuf)": lambda: MVPPolicy(MVPConfig(detect_buffer_z_m=200.0)),
    "noise150 (all components)": lambda: noisy(noise_pos_m=150, noise_alt_m=15,
                                               noise_vel_mps=3, dropout=0.02),
    "position noise 150 m only": lambda: noisy(noise_pos_m=150),
    "velocity noise 3 m/s only": lambda: noisy(noise_vel_mps=3),
    "velocity noise 0.01 m/s only": lambda: noisy(noise_vel_mps=0.01),
    "altitude noise 15 m only": lambda: noisy(noise_alt_m=15),
    "altitude noise 0.01 m only": lambda: noisy(noise_alt_m=0.01),
    "altitude noise 1 µm only": lambda: noisy(noise_alt_m=1e-6),
    "dropout 2 % only": lambda: noisy(dropout=0.02),
}


def main() -> None:
    print("| MVP | " + " | ".join(METRICS) + " |")
    print("|---|" + "---|" * len(METRICS))
    for name, make in CASES.items():
        runs = fly(make(), day_config(2.0, 7200.0), [1000, 1001])
        m = [all_metrics(r) for r in runs]
        print(f"| {name} | " + " | ".join(f"{np.mean([x[k] for x in m]):.1f}" for k in METRICS)
              + " |", flush=True)


if __name__ == "__main__":
    main()
