"""The phases of a training run, which :class:`~marl_atc.training.trainer.Trainer` runs in order.

* :class:`ImitationPhase` - DAgger from a rule-based expert (``training.imitation.rounds > 0``,
  :mod:`marl_atc.training.imitation`); its log rows use steps ≤ 0 and ``last.pt`` is written
  after it, so a resumed run never repeats it;
* :class:`UpdatePhase` ``critic_warmup`` - the first ``training.critic_warmup_updates`` RL updates,
  in which the actor's learning rate is 0 (a warm-started actor stays put while the critic fits);
* :class:`UpdatePhase` ``a2c`` / ``ppo`` - RL updates until the budget is spent.

Between updates the trainer runs the periodic phases: :class:`SafetyEvalPhase`, a short greedy
evaluation on held-out seeds every ``training.safety_eval.every`` updates
(:mod:`marl_atc.training.safety_eval`), logged as ``safety/*``.

A phase's :meth:`run` returns whether it finished (the trainer then records it in the
checkpoint and skips it on resume); an update phase stopped by the budget has not.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np

from marl_atc.training.config import SafetyEvalConfig, TrainConfig

if TYPE_CHECKING:
    from marl_atc.training.trainer import Trainer

__all__ = ["ImitationPhase", "Phase", "SafetyEvalPhase", "UpdatePhase", "phases_for",
           "periodic_phases_for"]


class Phase(Protocol):
    """One stage of a run."""

    name: str
    #: Write ``last.pt`` when the phase has finished.
    checkpoint_after: bool

    def run(self, trainer: Trainer) -> bool:
        """Run the phase on ``trainer``; True when it finished (not stopped by the budget)."""


@dataclass
class ImitationPhase:
    """DAgger warm start of the actor (``training.imitation``) before any RL update."""

    name: ClassVar[str] = "imitation"
    checkpoint_after: ClassVar[bool] = True

    def run(self, trainer: Trainer) -> bool:
        """Fit the actor to the expert; adds its summary to ``trainer.notes``."""
        from marl_atc.training.imitation import IMITATION_STREAM, imitation_env, pretrain

        cfg = trainer.cfg
        im = cfg.training.imitation
        # Its own env and noise stream, apart from the RL env's traffic.
        im_seed = int(np.random.SeedSequence([cfg.seed, IMITATION_STREAM]).generate_state(1)[0])
        t0 = time.perf_counter()
        stats = pretrain(cfg, trainer.modules, functools.partial(imitation_env, cfg, im_seed),
                         cfg.seed, trainer.logger)
        # Its time is its own: the run's wall_time_s (the budget's) counts the RL updates only.
        trainer.notes.append(f"imitation: {im.rounds} DAgger round{'s' if im.rounds != 1 else ''}"
                             f" in {time.perf_counter() - t0:.0f} s, accuracy "
                             f"{stats.get('imitation_accuracy', float('nan')):.3f} on "
                             f"{stats.get('imitation_samples', 0):.0f} expert-labelled samples")
        return True


@dataclass
class UpdatePhase:
    """RL updates (A2C or PPO, ``training.algorithm``) with the actor's learning rate
    ``actor_lr``, until ``counters["updates"]`` reaches ``end_update`` (``None``: until the
    budget is spent) or the budget is spent."""

    name: str
    actor_lr: float
    end_update: int | None = None
    checkpoint_after: ClassVar[bool] = False

    def run(self, trainer: Trainer) -> bool:
        """Collect and update until the phase's end or the budget; True at the phase's end."""
        trainer.ensure_anchor()
        while not self._ended(trainer):
            if trainer.budget_reached():
                return False
            trainer.update(self.actor_lr)
        return True

    def _ended(self, trainer: Trainer) -> bool:
        return self.end_update is not None and trainer.counters["updates"] >= self.end_update


@dataclass
class SafetyEvalPhase:
    """Every ``cfg.every`` updates: the safety figures of a short greedy evaluation."""

    cfg: SafetyEvalConfig
    name: ClassVar[str] = "safety_eval"

    def due(self, updates: int) -> bool:
        """Whether to run after update number ``updates``."""
        return bool(self.cfg.every) and updates % self.cfg.every == 0

    def run(self, trainer: Trainer) -> dict[str, float]:
        """The ``safety/*`` scalars and ``safety/eval_s``, its wall time, which counts in the
        run's wall time but not in the next update's throughput (``trainer.pause``)."""
        from marl_atc.training.safety_eval import safety_eval

        t0 = time.perf_counter()
        metrics = safety_eval(trainer.modules.actor_net, trainer.cfg.obs, self.cfg)
        eval_s = time.perf_counter() - t0
        trainer.pause(eval_s)
        return {**metrics, "safety/eval_s": eval_s}


def phases_for(cfg: TrainConfig) -> list[Phase]:
    """The phases of a run of ``cfg``, in order."""
    t = cfg.training
    phases: list[Phase] = []
    if t.imitation.rounds > 0:
        phases.append(ImitationPhase())
    if t.critic_warmup_updates > 0:
        phases.append(UpdatePhase("critic_warmup", 0.0, t.critic_warmup_updates))
    phases.append(UpdatePhase(t.algorithm, t.lr_actor))
    return phases


def periodic_phases_for(cfg: TrainConfig) -> list[SafetyEvalPhase]:
    """The phases run between updates (after the update whose number they are due at)."""
    se = cfg.training.safety_eval
    return [SafetyEvalPhase(se)] if se.every else []
