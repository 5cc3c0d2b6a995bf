"""Safety figures during training: a short greedy evaluation flown every few updates.

Training return says little about avoidance (the paper's reward pays the nominal controller
more than MVP), so a run that is meant to learn avoidance logs, every
``training.safety_eval.every`` updates, what the final evaluation measures: losses of
separation per hour, % potential conflicts solved, % correct exits, crashes and delay, from
``hours`` of Poisson traffic at ``density`` flown by the current actor (greedy, as evaluated).

The days use seeds ``seed_base + k`` (default 1 000 000 + k), far from the evaluation seeds
(``conf/evaluate.yaml``: 0-4) and from the training streams, so the final figures are never
flown during training.  Scalars are logged as ``safety/<metric>``.
"""

from __future__ import annotations

import numpy as np
import torch

from marl_atc.sim.obs_spec import ObsSpec
from marl_atc.training.config import SafetyEvalConfig

__all__ = ["SAFETY_METRICS", "SafetyEvalConfig", "safety_eval"]

#: Metrics of :mod:`marl_atc.evaluation.metrics` logged during training.
SAFETY_METRICS = ("los_per_hour", "conflicts_solved_pct", "correct_exit_pct", "crashes",
                  "avg_delay_s", "avg_extra_maneuvers")


def safety_eval(actor_net: torch.nn.Module, obs: ObsSpec, cfg: SafetyEvalConfig
                ) -> dict[str, float]:
    """Fly ``cfg.n_seeds`` days of ``cfg.hours`` with the greedy actor; mean of each metric.

    ``obs`` is the observation settings the actor was built for (the run's ``cfg.obs``).  The
    network is put back in training mode afterwards.
    """
    from marl_atc.baselines.learned import LearnedPolicy
    from marl_atc.evaluation import all_metrics, day_config, fly

    was_training = actor_net.training
    device = next(actor_net.parameters()).device
    policy = LearnedPolicy(actor_net, obs, device=device, name="training")
    day = day_config(cfg.density, duration_s=cfg.hours * 3600.0)
    try:
        runs = fly(policy, day, [cfg.seed_base + k for k in range(cfg.n_seeds)])
    finally:
        actor_net.train(was_training)
    per_run = [all_metrics(run) for run in runs]
    return {f"safety/{m}": float(np.mean([r[m] for r in per_run])) for m in SAFETY_METRICS}
