"""The phases of a training run: callbacks that :class:`~marl_atc.training.trainer.Trainer` calls.

* :class:`ImitationPhase` - DAgger from a rule-based expert (``training.imitation.rounds > 0``,
  :mod:`marl_atc.training.imitation`); its log rows use steps ≤ 0 and ``last.pt`` is written
  after it, so a resumed run never repeats it;
* :class:`UpdatePhase` ``critic_warmup`` - the first ``training.critic_warmup_updates`` RL updates,
  in which the actor's learning rate is 0 (a warm-started actor stays put while the critic fits);
* :class:`UpdatePhase` ``a2c`` / ``ppo`` - RL updates until the budget is spent;
* :class:`SafetyEvalPhase` - after every ``training.safety_eval.every``-th update, a short greedy
  evaluation on held-out seeds (:mod:`marl_atc.training.safety_eval`), logged as ``safety/*``.

Every phase is a :class:`Phase`: the trainer calls :meth:`Phase.run` of the phases of the
schedule (:func:`phases_for`) in turn, and :meth:`Phase.after_update` of every phase, scheduled
or not (:func:`periodic_phases_for`), after every RL update.  Both receive a
:class:`RunContext`: what a phase may see of the run and the operations it may ask for, so no
phase holds the trainer (and this module does not import it).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from marl_atc.training.config import SafetyEvalConfig, TrainConfig
from marl_atc.training.safety_eval import safety_eval

if TYPE_CHECKING:
    from marl_atc.training.builders import Modules

__all__ = ["ImitationPhase", "Phase", "RunContext", "SafetyEvalPhase", "UpdatePhase",
           "periodic_phases_for", "phases_for"]


@dataclass(frozen=True)
class RunContext:
    """What the trainer hands a phase.

    Attributes:
        cfg: the job's config.
        modules: the networks (:class:`~marl_atc.training.builders.Modules`), trained or
            evaluated in place.
        logger: the run's TorchRL logger, or None.
        notes: summaries for the run's last log line; a phase appends its own.
        counters: the run's counters, read only (``updates``, ``episodes``, ``frames``,
            ``aircraft_steps``, ``wall_time_s``).
        update: ``update(actor_lr)`` collects one ``[B, T]`` batch and makes one RL update
            with the actor's learning rate ``actor_lr``; returns the scalars logged with it.
        budget_reached: ``budget_reached()``, whether the run's budget is spent.
        ensure_anchor: ``ensure_anchor()`` freezes the KL anchor (``training.anchor_kl_coef >
            0``) as the actor is now, unless the run has one.
        pause: ``pause(seconds)`` counts ``seconds`` of work between updates in the run's wall
            time, but not in the next update's throughput.
    """

    cfg: TrainConfig
    modules: Modules
    logger: Any
    notes: list[str]
    counters: Mapping[str, Any]
    update: Callable[[float], dict[str, float]]
    budget_reached: Callable[[], bool]
    ensure_anchor: Callable[[], None]
    pause: Callable[[float], None]


class Phase(Protocol):
    """One phase of a run.  Subclass it to inherit the do-nothing hooks."""

    name: str
    #: Write ``last.pt`` when :meth:`run` has finished.
    checkpoint_after: ClassVar[bool] = False

    def run(self, ctx: RunContext) -> bool:
        """The phase's turn in the schedule.  True when it finished (the trainer records it in
        the checkpoint and skips it on resume), False when the budget stopped it (the run
        ends)."""
        return True

    def after_update(self, ctx: RunContext) -> dict[str, float]:
        """Called after every RL update, whichever phase made it (``ctx.counters`` counts it
        already); the scalars to log with that update."""
        return {}


@dataclass
class ImitationPhase(Phase):
    """DAgger warm start of the actor (``training.imitation``) before any RL update."""

    name: ClassVar[str] = "imitation"
    checkpoint_after: ClassVar[bool] = True

    def run(self, ctx: RunContext) -> bool:
        """Fit the actor to the expert; adds its summary to ``ctx.notes``."""
        # Imported here: it pulls in the baselines (the expert), which a run without
        # imitation has no use for.
        from marl_atc.training.builders import build_imitation_env
        from marl_atc.training.imitation import IMITATION_STREAM, pretrain

        cfg = ctx.cfg
        im = cfg.training.imitation
        # Its own env and noise stream, apart from the RL env's traffic.
        im_seed = int(np.random.SeedSequence([cfg.seed, IMITATION_STREAM]).generate_state(1)[0])
        t0 = time.perf_counter()
        stats = pretrain(im, cfg.obs, cfg.training.max_grad_norm, cfg.logger.progress_bar,
                         ctx.modules, functools.partial(build_imitation_env, cfg, im_seed),
                         cfg.seed, ctx.logger)
        # Its time is its own: the run's wall_time_s (the budget's) counts the RL updates only.
        ctx.notes.append(f"imitation: {im.rounds} DAgger round{'s' if im.rounds != 1 else ''}"
                         f" in {time.perf_counter() - t0:.0f} s, accuracy "
                         f"{stats.get('imitation_accuracy', float('nan')):.3f} on "
                         f"{stats.get('imitation_samples', 0):.0f} expert-labelled samples")
        return True


@dataclass
class UpdatePhase(Phase):
    """RL updates (A2C or PPO, ``training.algorithm``) with the actor's learning rate
    ``actor_lr``, until ``counters["updates"]`` reaches ``end_update`` (``None``: until the
    budget is spent) or the budget is spent."""

    name: str
    actor_lr: float
    end_update: int | None = None

    def run(self, ctx: RunContext) -> bool:
        """Collect and update until the phase's end or the budget; True at the phase's end."""
        ctx.ensure_anchor()
        while not self._ended(ctx.counters["updates"]):
            if ctx.budget_reached():
                return False
            ctx.update(self.actor_lr)
        return True

    def _ended(self, updates: int) -> bool:
        return self.end_update is not None and updates >= self.end_update


@dataclass
class SafetyEvalPhase(Phase):
    """Every ``cfg.every`` updates: the safety figures of a short greedy evaluation.  It has no
    turn of its own (:meth:`run` is the protocol's no-op); it works in :meth:`after_update`."""

    cfg: SafetyEvalConfig
    name: ClassVar[str] = "safety_eval"

    def due(self, updates: int) -> bool:
        """Whether to run after update number ``updates``."""
        return bool(self.cfg.every) and updates % self.cfg.every == 0

    def after_update(self, ctx: RunContext) -> dict[str, float]:
        """When due, the ``safety/*`` scalars and ``safety/eval_s``, its wall time, which counts
        in the run's wall time but not in the next update's throughput (``ctx.pause``)."""
        if not self.due(ctx.counters["updates"]):
            return {}
        t0 = time.perf_counter()
        metrics = safety_eval(ctx.modules.actor_net, ctx.cfg.obs, self.cfg)
        eval_s = time.perf_counter() - t0
        ctx.pause(eval_s)
        return {**metrics, "safety/eval_s": eval_s}


def phases_for(cfg: TrainConfig) -> list[Phase]:
    """The schedule of a run of ``cfg``: the phases whose :meth:`Phase.run` is called, in
    order."""
    t = cfg.training
    phases: list[Phase] = []
    if t.imitation.rounds > 0:
        phases.append(ImitationPhase())
    if t.critic_warmup_updates > 0:
        phases.append(UpdatePhase("critic_warmup", 0.0, t.critic_warmup_updates))
    phases.append(UpdatePhase(t.algorithm, t.lr_actor))
    return phases


def periodic_phases_for(cfg: TrainConfig) -> list[Phase]:
    """The phases of a run of ``cfg`` that only act after updates (:meth:`Phase.after_update`),
    outside the schedule."""
    se = cfg.training.safety_eval
    return [SafetyEvalPhase(se)] if se.every else []
