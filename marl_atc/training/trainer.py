"""The :class:`Trainer`: one training run as an object that owns its parts and its state.

``Trainer.from_config(cfg).fit()`` (or :func:`train`) runs a whole job: the phases of
:mod:`marl_atc.training.phases` (imitation, critic warm-up, A2C/PPO updates, with the periodic
safety evaluation), each update collecting a ``[B, T]`` batch, running GAE and one A2C (or PPO)
update, logging and checkpointing.

Run directory layout (``cfg.run_dir``)::

    last.pt            every ``checkpoint_every`` updates (atomic), the resume point
    final.pt           when the budget is reached
    <exp_name>/scalars/<metric>.csv   TorchRL CSVLogger output, one "update,value" row per update

Budget: ``training.episodes`` finished airspace episodes (root ``done``; paper: 5000), or
``training.max_updates`` updates / ``training.max_wall_time_s`` seconds if set and reached first.
Progress counts the budget's unit; every checkpoint and the end of the run log a line (Hydra's
``train.log``).  The phases (:mod:`marl_atc.training.phases`) are callbacks the trainer calls
with a :class:`~marl_atc.training.phases.RunContext`.

With ``training.anchor_kl_coef > 0`` a frozen copy of the actor as RL starts is the KL anchor
(stored in every checkpoint, restored on resume).

Resume equals never stopping: :meth:`Trainer.state_dict` (the checkpoint,
:mod:`marl_atc.checkpoint`) holds, besides networks, optimiser, counters and the run's torch
random stream, the phases done, the episode statistics in progress and the state of data
collection - the simulator mid-episode with its traffic queues and generators, the collector's
carrier, counters and trajectory-id pool (:mod:`marl_atc.training.collection`).  ``resume=True``
loads ``<run_dir>/last.pt`` (:meth:`Trainer.load_state_dict` applies all of it, building the
collector on the stored episodes), trims CSV rows logged after it and appends; a run stopped
after update ``k`` and resumed then reaches the checkpoint of one that never stopped, bit for
bit (wall-time figures apart).  Not so for a checkpoint without that state (written before it
existed, or by the Ray backend, whose envs live in its workers): the run then continues with
fresh episodes from an env seeded with ``(seed, updates done)`` - deterministic, but not the
uninterrupted run.  The config passed on resume is the one used (e.g. a larger budget); the
networks must match, and a changed simulator or batch layout also starts fresh episodes.
Without stored episodes to continue, the collector is built at the first RL update.

Randomness: the simulator draws from its own ``SeedSequence([seed, ...])`` generators, torch
from the run's own stream (:class:`~marl_atc.training.rng.TorchStream`, seeded with
``cfg.seed``), so the caller's torch RNG state is untouched.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import sys
import time
import warnings
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import torch

from marl_atc.checkpoint import load_checkpoint, save_checkpoint, training_checkpoint
from marl_atc.rl import keys as K
from marl_atc.training.builders import (
    Modules,
    build_collector,
    build_env,
    build_loss,
    build_modules,
    build_optimizer,
    frozen_copy,
    obs_and_action_dims,
    resolve_device,
    warm_start,
)
from marl_atc.training.collection import Collection
from marl_atc.training.config import TrainConfig, config_to_dict
from marl_atc.training.loggers import EpisodeTracker, log_scalars, make_logger, trim_csv_scalars
from marl_atc.training.losses import compute_advantage, update
from marl_atc.training.phases import Phase, RunContext, periodic_phases_for, phases_for
from marl_atc.training.rng import TorchStream

__all__ = ["FINAL", "LAST", "Trainer", "train"]

LAST, FINAL = "last.pt", "final.pt"
log = logging.getLogger(__name__)

#: Stored-config parts that must be unchanged for a resume to continue the stored episodes.
_COLLECTION_SETUP = (("sim",), ("obs",), ("training", "n_airspaces"), ("training", "max_slots"),
                     ("training", "collector_backend"))


def train(cfg: TrainConfig) -> dict[str, Any]:
    """Run the training job ``cfg`` (:meth:`Trainer.from_config`, then :meth:`Trainer.fit`)."""
    return Trainer.from_config(cfg).fit()


def _fresh_counters() -> dict[str, Any]:
    return {"episodes": 0, "frames": 0, "aircraft_steps": 0, "updates": 0, "wall_time_s": 0.0}


class Trainer:
    """A training run: env, collection, networks, loss, optimiser, logger, counters and budget.

    Build it with :meth:`from_config` (which also resumes ``<run_dir>/last.pt``); :meth:`fit`
    runs the remaining phases and writes ``final.pt``; :meth:`state_dict` is the checkpoint
    and :meth:`load_state_dict` continues from one.  The phases see the run only through the
    :class:`~marl_atc.training.phases.RunContext` the trainer hands them.

    Args:
        cfg: the job's config, with a concrete ``device`` (:func:`resolve_device`).
        modules, loss, optimizer: the networks (:func:`build_modules`), their TorchRL loss and
            optimiser.
        env: the batched training env (the ``sync`` collector steps it; the Ray backend closes
            it and builds its workers' envs with ``env_maker``).
        env_maker: builds an env like ``env``.
        rng: the run's torch random stream; ``modules`` were initialised from it.
        logger: a TorchRL logger or None.
    """

    def __init__(self, cfg: TrainConfig, modules: Modules, loss, optimizer: torch.optim.Optimizer,
                 env, env_maker, rng: TorchStream, logger=None) -> None:
        self.cfg = cfg
        self.run_dir = Path(cfg.run_dir)
        self.config_dict = config_to_dict(cfg)
        self.device = torch.device(cfg.device)
        self.modules, self.loss, self.optimizer = modules, loss, optimizer
        obs_dim, n_actions = obs_and_action_dims(env)
        self.actor_spec = {"obs_dim": obs_dim, "n_actions": n_actions}
        self.collection = Collection(functools.partial(build_collector, cfg),
                                     cfg.training.collector_backend == "sync", env, env_maker,
                                     modules.policy)
        self.rng = rng
        self.logger = logger
        self.counters = _fresh_counters()
        self.phases: list[Phase] = phases_for(cfg)
        self.periodic: list[Phase] = periodic_phases_for(cfg)
        self.phases_done: list[str] = []
        self.anchor: torch.nn.Module | None = None      # training.anchor_kl_coef > 0
        t = cfg.training
        n_envs = t.n_airspaces * (t.num_collectors if t.collector_backend == "ray" else 1)
        self.tracker = EpisodeTracker(n_envs, cfg.reward.crash_penalty)
        self.episode_means: dict[str, float] = {}
        self.metrics: dict[str, float] = {}
        self.notes: list[str] = []                        # phase summaries for the last line
        self._ctx: RunContext | None = None               # the phases' view, set by fit()
        self._bar = None
        self._tic = 0.0

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_config(cls, cfg: TrainConfig) -> Trainer:
        """Build the run of ``cfg``: validate, resolve the device, create the run directory,
        build env, networks (initialised or warm-started, ``training.init_from``), loss,
        optimiser and logger; with ``resume=True`` continue from ``<run_dir>/last.pt``.

        Raises:
            ValueError: an invalid config.
            FileExistsError: ``last.pt`` exists and ``resume`` is off.
        """
        cfg.validate()
        torch.set_num_threads(cfg.num_threads)
        # Env, collector and checkpoint config all see the concrete device ("auto" resolved).
        cfg = dataclasses.replace(cfg, device=str(resolve_device(cfg.device)))
        run_dir = Path(cfg.run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        state = _resume_point(cfg)
        updates = state["counters"]["updates"] if state else 0
        # Fresh episodes are seeded by the updates done (a checkpoint without collection state).
        env_seed = int(np.random.SeedSequence([cfg.seed, updates]).generate_state(1)[0])
        env_maker = functools.partial(build_env, cfg, env_seed)
        rng = TorchStream(cfg.seed)
        with rng.active():
            env = env_maker()
            obs_dim, n_actions = obs_and_action_dims(env)
            modules = build_modules(cfg.model, obs_dim, n_actions, cfg.device, cfg.sim.airspace)
            loss = build_loss(cfg.training, modules)
            optimizer = build_optimizer(cfg.training, modules)
        trainer = cls(cfg, modules, loss, optimizer, env, env_maker, rng)
        if state is not None:
            trainer.load_state_dict(state)
        elif cfg.training.init_from:
            warm_start(modules, cfg.training.init_from, trainer.device)
        if cfg.logger.backend == "csv":
            # Rows logged after the checkpoint resumed from (all rows of a run killed before
            # its first checkpoint, which this fresh start replaces).
            trim_csv_scalars(run_dir, cfg.logger.exp_name, updates if state else -(2**62))
        trainer.logger = make_logger(cfg.logger, run_dir, trainer.config_dict)
        return trainer

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """The checkpoint of the run as it stands (:func:`marl_atc.checkpoint.training_checkpoint`):
        everything :meth:`load_state_dict` needs to continue exactly from here."""
        resume: dict[str, Any] = {"phases_done": list(self.phases_done),
                                  "tracker": self.tracker.state_dict(),
                                  "episode_means": dict(self.episode_means)}
        collection = self.collection.state_dict()
        if collection is not None:
            resume["collection"] = collection
        return training_checkpoint(
            actor=self.modules.actor_net.state_dict(),
            critic=self.modules.critic_net.state_dict(),
            optimizer=self.optimizer.state_dict(), rng=self.rng.state(),
            config=self.config_dict, counters=self.counters, actor_spec=self.actor_spec,
            anchor=None if self.anchor is None else self.anchor.state_dict(), resume=resume)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Continue from checkpoint ``state`` (:meth:`state_dict`, or a checkpoint written
        before the resume state existed: networks, optimiser, counters and RNG only), all of
        it at once: with the collection state the collector is built here, on the stored
        episodes.  Call before :meth:`fit`."""
        self.modules.actor_net.load_state_dict(state["actor"])
        self.modules.critic_net.load_state_dict(state["critic"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.counters = dict(state["counters"])
        if self.cfg.training.anchor_kl_coef > 0 and "anchor" in state:
            self.anchor = frozen_copy(self.modules.actor_net)
            self.anchor.load_state_dict(state["anchor"])
        resume = state.get("resume")
        if resume is None:
            # Written before the resume state: every such checkpoint follows the imitation.
            self.phases_done = [p.name for p in self.phases if p.name == "imitation"]
        else:
            self._load_resume(resume, state["config"])
        # Last: building the collector above drew actions from the stream (TorchRL probes the
        # policy); the stopped run made that draw before its checkpoint, so the resumed
        # stream goes on from the checkpoint's state.
        self.rng.set_state(state["rng"])

    def _load_resume(self, resume: dict[str, Any], stored_config: dict[str, Any]) -> None:
        """The checkpoint's ``resume`` entry: phases done, episode statistics, collection."""
        self.phases_done = list(resume["phases_done"])
        self.tracker.load_state_dict(resume["tracker"])
        self.episode_means = dict(resume["episode_means"])
        collection = resume.get("collection")
        if collection is not None and not self._same_collection_setup(stored_config):
            warnings.warn("the simulator or batch settings differ from the checkpoint's: the "
                          "resumed run starts fresh episodes", stacklevel=3)
            collection = None
        if collection is not None:
            with self.rng.active():
                self.collection.load_state_dict(collection)

    def _same_collection_setup(self, stored: dict[str, Any]) -> bool:
        def part(config, path):
            for key in path:
                config = config.get(key) if isinstance(config, dict) else None
            return config

        return all(part(stored, p) == part(self.config_dict, p) for p in _COLLECTION_SETUP)

    def save(self, name: str) -> Path:
        """Write :meth:`state_dict` to ``<run_dir>/<name>`` atomically."""
        return save_checkpoint(self.run_dir / name, self.state_dict())

    # ------------------------------------------------------------------ running
    def fit(self) -> dict[str, Any]:
        """Run the phases not done yet, write ``last.pt`` and ``final.pt``, return a summary
        (once per trainer: the collector is shut down at the end).

        Summary keys: ``run_dir``, ``final_checkpoint``, ``counters`` and ``last_metrics`` (the
        last update's logged scalars).
        """
        self._ctx = self._context()
        with self.rng.active():
            try:
                self._run_phases()
                self.save(LAST)
                final = self.save(FINAL)
            finally:
                self._close()
        parts = [*self.notes, _rl_note(self.counters, self.cfg.training.critic_warmup_updates)]
        if self.metrics:
            parts.append(_summary(self.metrics))
        log.info("finished: %s; final checkpoint %s; logs %s", "; ".join(parts), final,
                 self.run_dir / self.cfg.logger.exp_name)
        return {"run_dir": str(self.run_dir), "final_checkpoint": str(final),
                "counters": self.counters, "last_metrics": self.metrics}

    def _context(self) -> RunContext:
        return RunContext(cfg=self.cfg, modules=self.modules, logger=self.logger,
                          notes=self.notes, counters=MappingProxyType(self.counters),
                          update=self._update, budget_reached=self.budget_reached,
                          ensure_anchor=self._ensure_anchor, pause=self._pause)

    def _run_phases(self) -> None:
        """Each phase of the schedule not done yet, in turn, until one is stopped by the
        budget."""
        for phase in self.phases:
            if phase.name in self.phases_done:
                continue
            if not phase.run(self._ctx):
                return
            self.phases_done.append(phase.name)
            if phase.checkpoint_after:
                self.save(LAST)      # a resumed run continues after this phase

    def budget_reached(self) -> bool:
        """Whether the run's budget (episodes, updates or wall time) is spent."""
        t, c = self.cfg.training, self.counters
        return (c["episodes"] >= t.episodes
                or (t.max_updates is not None and c["updates"] >= t.max_updates)
                or (t.max_wall_time_s is not None and c["wall_time_s"] >= t.max_wall_time_s))

    def _ensure_anchor(self) -> None:
        """The context's ``ensure_anchor``: freeze the KL anchor (``training.anchor_kl_coef >
        0``) as the actor RL starts from, unless a checkpoint gave it."""
        if self.cfg.training.anchor_kl_coef > 0 and self.anchor is None:
            self.anchor = frozen_copy(self.modules.actor_net)

    def _pause(self, seconds: float) -> None:
        """The context's ``pause``: count ``seconds`` of work between updates (an evaluation)
        in the run's wall time, but not in the next update's throughput."""
        self.counters["wall_time_s"] += seconds
        self._tic += seconds

    def _update(self, actor_lr: float) -> dict[str, float]:
        """The context's ``update``: collect one ``[B, T]`` batch and make one update with the
        actor's learning rate ``actor_lr``; log it with every phase's
        :meth:`~marl_atc.training.phases.Phase.after_update` scalars, checkpoint when due;
        return its scalars."""
        self._start_updates()
        batch = self.collection.next_batch().to(self.device)
        n_eps = self.tracker.update(batch)              # before the reward scale: env units
        airspace_steps, aircraft_steps = batch.numel(), int(batch.get(K.MASK_KEY).sum())
        stats = self._learn(batch, actor_lr)
        self.collection.sync_policy()
        elapsed = self._count(n_eps, airspace_steps, aircraft_steps)
        # Last finished episodes' means stay logged until newer episodes finish.
        self.episode_means = self.tracker.pop_means() or self.episode_means
        metrics = {**stats, **self.episode_means,
                   "episodes": self.counters["episodes"],
                   "aircraft_steps_per_s": aircraft_steps / elapsed,
                   "airspace_steps_per_s": airspace_steps / elapsed,
                   "mean_aircraft_present": aircraft_steps / airspace_steps}
        for phase in (*self.phases, *self.periodic):
            metrics.update(phase.after_update(self._ctx))
        self.metrics = metrics
        self._log_update(metrics)
        return metrics

    def _learn(self, batch, actor_lr: float) -> dict[str, float]:
        """GAE and one A2C/PPO update on ``batch`` ``[B, T]`` (its rewards scaled in place by
        ``training.reward_scale``); the loss scalars."""
        t = self.cfg.training
        if t.reward_scale != 1.0:
            key = ("next", *K.REWARD_KEY)
            batch.set(key, batch.get(key) * t.reward_scale)
        compute_advantage(self.loss, batch, t, self.anchor)
        for group in self.optimizer.param_groups:
            if group.get("name") == "actor":
                group["lr"] = actor_lr
        return update(self.loss, self.optimizer, self.modules, batch, t)

    def _count(self, episodes: int, airspace_steps: int, aircraft_steps: int) -> float:
        """Count one update of that many finished episodes and steps; its wall time in s."""
        toc = time.perf_counter()
        elapsed, self._tic = toc - self._tic, toc
        c = self.counters
        c["updates"] += 1
        c["episodes"] += episodes
        c["frames"] += airspace_steps
        c["aircraft_steps"] += aircraft_steps
        c["wall_time_s"] += elapsed
        return elapsed

    def _log_update(self, metrics: dict[str, float]) -> None:
        """Log the update's scalars, move the progress bar, write ``last.pt`` when due."""
        c = self.counters
        log_scalars(self.logger, metrics, c["updates"])
        self._show_progress()
        if c["updates"] % self.cfg.checkpoint_every == 0:
            self.save(LAST)
            log.info("update %d: %d episodes, %d aircraft-steps, %.0f s; %s", c["updates"],
                     c["episodes"], c["aircraft_steps"], c["wall_time_s"], _summary(metrics))

    # ------------------------------------------------------------------ progress
    def _start_updates(self) -> None:
        """At the first update: start the collector (unless a resume started it), the
        progress bar and the update clock.  Not earlier: TorchRL's probe of the policy as the
        collector is built draws from the run's stream, after the imitation phase's draws."""
        if self._bar is not None:
            return
        from tqdm.auto import tqdm

        self.collection.start()
        unit, total = _progress_unit(self.cfg.training)
        # Non-interactive output (a log file, a cluster job): a line every 30 s, not a flood.
        interactive = sys.stderr.isatty()
        self._bar = tqdm(total=total, initial=min(_progress(unit, self.counters), total),
                         unit=unit, disable=not self.cfg.logger.progress_bar,
                         dynamic_ncols=interactive, mininterval=0.5 if interactive else 30.0,
                         desc="training")
        self._bar.refresh()
        self._tic = time.perf_counter()

    def _show_progress(self) -> None:
        unit, total = _progress_unit(self.cfg.training)
        self._bar.update(min(_progress(unit, self.counters), total) - self._bar.n)
        means = self.episode_means
        if "episode_return_per_aircraft" in means:
            # Only once an episode has ended: before that no return has been measured, and a
            # default 0.00 would read as a result.
            self._bar.set_postfix(ret=f"{means['episode_return_per_aircraft']:.2f}",
                                  crashes=f"{means.get('crashed_aircraft_per_episode', 0.0):.1f}",
                                  refresh=False)

    def _close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        self.collection.close()


def _resume_point(cfg: TrainConfig) -> dict[str, Any] | None:
    """The checkpoint a run of ``cfg`` continues from (None: a fresh start)."""
    last = Path(cfg.run_dir) / LAST
    if last.exists():
        if not cfg.resume:
            raise FileExistsError(f"{last} exists: pass resume=true to continue that run, or "
                                  "choose another run_dir")
        return load_checkpoint(last, map_location=cfg.device)
    if cfg.resume:
        warnings.warn(f"resume=true but {last} does not exist: starting a new run", stacklevel=3)
    return None


def _progress_unit(t) -> tuple[str, int]:
    """The unit of the budget that ends the run first (updates or seconds when capped, else
    episodes), and its total, so the bar counts toward the real end."""
    if t.max_updates is not None:
        return "update", t.max_updates
    if t.max_wall_time_s is not None:
        return "s", int(math.ceil(t.max_wall_time_s))
    return "ep", t.episodes


def _progress(unit: str, counters: dict[str, Any]) -> int:
    key = {"update": "updates", "s": "wall_time_s", "ep": "episodes"}[unit]
    return int(counters[key])


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _rl_note(counters: dict[str, Any], critic_warmup_updates: int) -> str:
    """What the RL phases did, for the last line: the updates (and how many of them trained
    the critic only), their wall time, the aircraft-steps, and the episodes only when some
    ended (a short run, or an imitation run with one critic update, ends none)."""
    n = counters["updates"]
    if n == 0:
        return "no RL update"
    warm = min(n, critic_warmup_updates)
    note = _plural(n, "RL update")
    if warm:
        note += " (critic only)" if warm == n else f" (the first {warm} critic only)"
    s = counters["wall_time_s"]
    note += (f" in {s:.1f} s" if s < 10 else f" in {s:.0f} s")
    note += f": {counters['aircraft_steps']} aircraft-steps"
    if counters["episodes"]:
        note += f", {_plural(counters['episodes'], 'episode')}"
    return note


def _summary(metrics: dict[str, float]) -> str:
    keys = ("episode_return_per_aircraft", "crashed_aircraft_per_episode",
            "safety/los_per_hour", "safety/conflicts_solved_pct", "safety/correct_exit_pct",
            "aircraft_steps_per_s")
    return ", ".join(f"{k} {metrics[k]:.4g}" for k in keys if k in metrics) or "no episode yet"
