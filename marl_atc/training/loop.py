"""The training loop: collect ``[B, T]`` batches, GAE, one A2C (or PPO) update, log, checkpoint.

Run directory layout (``cfg.run_dir``)::

    last.pt            every ``checkpoint_every`` updates (atomic), the resume point
    final.pt           when the budget is reached
    <exp_name>/scalars/<metric>.csv   TorchRL CSVLogger output, one "update,value" row per update

Phases: an optional imitation (DAgger) phase (``training.imitation.rounds > 0``, see
:mod:`marl_atc.training.imitation`; its CSV rows use steps ≤ 0, and ``last.pt`` is written after
it), then RL updates, the first ``training.critic_warmup_updates`` of them critic-only.

With ``training.anchor_kl_coef > 0`` a frozen copy of the actor as RL starts is the KL anchor
(stored in every checkpoint, restored on resume); with ``training.safety_eval.every = N`` a short
greedy evaluation on held-out seeds is logged as ``safety/*`` every N updates
(:mod:`marl_atc.training.safety_eval`).  Progress counts the budget's unit; every checkpoint and
the end of the run log a line (Hydra's ``train.log``).

Budget: ``training.episodes`` finished airspace episodes (root ``done``; paper: 5000), or
``training.max_updates`` updates / ``training.max_wall_time_s`` seconds if set and reached first.

Resume: ``resume=True`` loads ``<run_dir>/last.pt`` - networks, optimiser, counters and the
torch/numpy/python RNG states - trims CSV rows logged after that checkpoint and appends.  The
simulator cannot be restored mid-episode, so a resumed run starts fresh episodes from an env seeded
with ``(seed, updates done)``: deterministic, but not bit-identical to an uninterrupted run.  The
config passed on resume is the one used (e.g. a larger budget); the networks must match.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import logging
import math
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from marl_atc.baselines.checkpoint import FORMAT_VERSION, load_checkpoint
from marl_atc.rl import keys as K
from marl_atc.sim import N_ACTIONS
from marl_atc.training.builders import (
    build_collector,
    build_env,
    build_loss,
    build_modules,
    build_optimizer,
)
from marl_atc.training.checkpoint import save_checkpoint
from marl_atc.training.config import TrainConfig, config_to_dict
from marl_atc.training.loggers import EpisodeTracker, log_scalars, make_logger, trim_csv_scalars
from marl_atc.training.losses import compute_advantage, update

__all__ = ["resolve_device", "train", "warm_start"]

LAST, FINAL = "last.pt", "final.pt"
log = logging.getLogger(__name__)


def resolve_device(name: str) -> torch.device:
    """``"auto"``: CUDA if available else CPU; ``"cuda[:N]"`` must be available."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(name)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise RuntimeError(f"device={name!r} requested but CUDA is not available "
                           "(use device=cpu or device=auto)")
    return dev


def _rng_state() -> dict[str, Any]:
    state = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: dict[str, Any]) -> None:
    # Checkpoints of earlier versions also hold numpy/python states: nothing here uses them.
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def warm_start(modules, path: str, device: torch.device) -> None:
    """Load the actor and critic of checkpoint ``path`` into ``modules`` (optimiser untouched).

    Evaluation-only exports (``export_policy``) carry both networks, so committed checkpoints
    warm-start too.  Observation widening is allowed: when this run observes more features than
    the source (``obs.n_intruders`` raised; the own features stay a prefix of the observation),
    the source's input weights fill the first columns and the new columns start at zero, so the
    warm-started network computes exactly the source's function until it learns to use them.

    Raises:
        FileNotFoundError / ValueError: missing or corrupt checkpoint, or weights that do not fit
            this run's model (e.g. another layer type); the message names it.
    """
    state = load_checkpoint(path, map_location=device)
    for name, net in (("actor", modules.actor_net), ("critic", modules.critic_net)):
        src = dict(state[name])
        own = net.state_dict()
        first = next(iter(own))          # the input layer's weight, [hidden, obs_dim]
        if first in src and src[first].ndim == 2 and own[first].ndim == 2:
            w_src, w_own = src[first], own[first]
            if w_src.shape[0] == w_own.shape[0] and w_src.shape[1] < w_own.shape[1]:
                widened = torch.zeros_like(w_own)
                widened[:, :w_src.shape[1]] = w_src
                src[first] = widened
        try:
            net.load_state_dict(src)
        except RuntimeError as err:
            raise ValueError(f"training.init_from={path}: its {name} does not fit this run's "
                             f"model/observation settings: {err}") from err


def _budget_reached(cfg: TrainConfig, counters: dict[str, Any]) -> bool:
    t = cfg.training
    return (counters["episodes"] >= t.episodes
            or (t.max_updates is not None and counters["updates"] >= t.max_updates)
            or (t.max_wall_time_s is not None and counters["wall_time_s"] >= t.max_wall_time_s))


def _obs_and_action_dims(env) -> tuple[int, int]:
    obs_dim = int(env.observation_spec[K.OBS_KEY].shape[-1])
    spec = env.full_action_spec[K.ACTION_KEY]
    n = getattr(spec, "n", None) or getattr(getattr(spec, "space", None), "n", None)
    return obs_dim, int(n or N_ACTIONS)


def train(cfg: TrainConfig) -> dict[str, Any]:
    """Train actor and critic as configured; return a summary dict.

    Summary keys: ``run_dir``, ``final_checkpoint``, ``counters`` and ``last_metrics`` (the last
    update's logged scalars).

    Randomness: the simulator draws from its own ``SeedSequence([seed, ...])`` generators.  Torch
    draws (weight init, TorchRL's action sampling, PPO minibatches) come from torch's default
    generator, which TorchRL's samplers offer no way to replace; it is seeded with ``cfg.seed``
    inside ``torch.random.fork_rng``, so the caller's RNG state is restored afterwards and
    runs in one process do not disturb each other.
    """
    cfg.validate()
    devices = list(range(torch.cuda.device_count())) if torch.cuda.is_available() else []
    with torch.random.fork_rng(devices=devices):
        torch.manual_seed(cfg.seed)
        return _train(cfg)


def _train(cfg: TrainConfig) -> dict[str, Any]:
    torch.set_num_threads(cfg.num_threads)
    device = resolve_device(cfg.device)
    # Env, collector and checkpoint config all see the concrete device ("auto" resolved).
    cfg = dataclasses.replace(cfg, device=str(device))
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    config_dict = config_to_dict(cfg)

    state = None
    if (run_dir / LAST).exists():
        if not cfg.resume:
            raise FileExistsError(f"{run_dir / LAST} exists: pass resume=true to continue that "
                                  "run, or choose another run_dir")
        state = load_checkpoint(run_dir / LAST, map_location=device)
    elif cfg.resume:
        warnings.warn(f"resume=true but {run_dir / LAST} does not exist: starting a new run",
                      stacklevel=2)
    counters = dict(state["counters"]) if state else {
        "episodes": 0, "frames": 0, "aircraft_steps": 0, "updates": 0, "wall_time_s": 0.0}

    env_seed = int(np.random.SeedSequence([cfg.seed, counters["updates"]]).generate_state(1)[0])
    env_maker = functools.partial(build_env, cfg, env_seed)
    probe = env_maker()
    obs_dim, n_actions = _obs_and_action_dims(probe)
    modules = build_modules(cfg.model, obs_dim, n_actions, device, cfg.sim.airspace)
    loss = build_loss(cfg.training, modules)
    optimizer = build_optimizer(cfg.training, modules)
    if state:
        modules.actor_net.load_state_dict(state["actor"])
        modules.critic_net.load_state_dict(state["critic"])
        optimizer.load_state_dict(state["optimizer"])
        _set_rng_state(state["rng"])
        if cfg.logger.backend == "csv":
            trim_csv_scalars(run_dir, cfg.logger.exp_name, counters["updates"])
    elif cfg.training.init_from:
        warm_start(modules, cfg.training.init_from, device)

    anchor: dict[str, torch.nn.Module] = {}   # set once RL starts (training.anchor_kl_coef)

    def checkpoint(name: str) -> Path:
        extra = {"anchor": anchor["net"].state_dict()} if anchor else {}
        return save_checkpoint(run_dir / name, {**extra,
            "format_version": FORMAT_VERSION,
            "actor": modules.actor_net.state_dict(),
            "critic": modules.critic_net.state_dict(),
            "optimizer": optimizer.state_dict(),
            "rng": _rng_state(),
            "config": config_dict,
            "counters": dict(counters),
            "actor_spec": {"obs_dim": obs_dim, "n_actions": n_actions},
        })

    if state is None and cfg.logger.backend == "csv":
        # Rows of a run killed before its first checkpoint: this fresh start replaces them.
        trim_csv_scalars(run_dir, cfg.logger.exp_name, -(2**62))
    logger = make_logger(cfg.logger, run_dir, config_dict)
    imitation_line = ""
    if state is None and cfg.training.imitation.rounds > 0:
        from marl_atc.training.imitation import IMITATION_STREAM, imitation_env, pretrain

        im_seed = int(np.random.SeedSequence([cfg.seed, IMITATION_STREAM]).generate_state(1)[0])
        im_stats = pretrain(cfg, modules, functools.partial(imitation_env, cfg, im_seed),
                            cfg.seed, logger)
        imitation_line = (f"imitation {cfg.training.imitation.rounds} rounds, accuracy "
                          f"{im_stats.get('imitation_accuracy', float('nan')):.3f} on "
                          f"{im_stats.get('imitation_samples', 0):.0f} samples; ")
        checkpoint(LAST)        # a resumed run continues after the imitation phase
    if cfg.training.anchor_kl_coef > 0:
        # The policy RL starts from; a resumed run restores the one its run started from.
        anchor["net"] = _frozen_copy(modules.actor_net)
        if state is not None and "anchor" in state:
            anchor["net"].load_state_dict(state["anchor"])
    metrics: dict[str, float] = {}
    if not _budget_reached(cfg, counters):
        metrics = _run(cfg, probe, env_maker, modules, loss, optimizer, counters, logger,
                       checkpoint, anchor.get("net"))
    else:
        probe.close()
    checkpoint(LAST)
    final = checkpoint(FINAL)
    log.info("finished: %s%d RL updates, %d episodes, %d aircraft-steps in %.0f s; %s; final "
             "checkpoint %s; logs %s", imitation_line, counters["updates"], counters["episodes"],
             counters["aircraft_steps"], counters["wall_time_s"], _summary(metrics), final,
             run_dir / cfg.logger.exp_name)
    return {"run_dir": str(run_dir), "final_checkpoint": str(final), "counters": counters,
            "last_metrics": metrics}


def _frozen_copy(net: torch.nn.Module) -> torch.nn.Module:
    """A frozen copy of ``net`` (the anchor of ``training.anchor_kl_coef``)."""
    anchor = copy.deepcopy(net).eval()
    anchor.requires_grad_(False)
    return anchor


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


def _summary(metrics: dict[str, float]) -> str:
    keys = ("episode_return_per_aircraft", "crashed_aircraft_per_episode",
            "safety/los_per_hour", "safety/conflicts_solved_pct", "safety/correct_exit_pct",
            "aircraft_steps_per_s")
    return ", ".join(f"{k} {metrics[k]:.4g}" for k in keys if k in metrics) or "no episode yet"


def _run(cfg, env, env_maker, modules, loss, optimizer, counters, logger, checkpoint, anchor
         ) -> dict[str, float]:
    from tqdm.auto import tqdm

    t = cfg.training
    device = next(modules.actor_net.parameters()).device
    if t.collector_backend == "sync":
        # Each batch is consumed within its iteration: the collector need not copy it.
        collector = build_collector(cfg, lambda: env, modules.policy, reuse_batch=True)
    else:
        env.close()
        collector = build_collector(cfg, env_maker, modules.policy)
    n_envs = t.n_airspaces * (t.num_collectors if t.collector_backend == "ray" else 1)
    tracker = EpisodeTracker(n_envs, cfg.sim.reward.crash_penalty)
    unit, total = _progress_unit(t)
    # Non-interactive output (a log file, a cluster job): a line every 30 s, not a flood.
    interactive = sys.stderr.isatty()
    bar = tqdm(total=total, initial=min(_progress(unit, counters), total), unit=unit,
               disable=not cfg.logger.progress_bar, dynamic_ncols=interactive,
               mininterval=0.5 if interactive else 30.0, desc="training")
    bar.refresh()
    metrics: dict[str, float] = {}
    episode_means: dict[str, float] = {}
    tic = time.perf_counter()
    try:
        for batch in collector:
            if batch.ndim > 2:  # Ray's sync collector may stack workers: [k, B, T]
                batch = batch.flatten(0, -2)
            batch = batch.to(device)
            n_eps = tracker.update(batch)
            airspace_steps = batch.numel()
            aircraft_steps = int(batch.get(K.MASK_KEY).sum())
            if t.reward_scale != 1.0:
                key = ("next", *K.REWARD_KEY)
                batch.set(key, batch.get(key) * t.reward_scale)
            compute_advantage(loss, batch, t, anchor)
            warmup = counters["updates"] < t.critic_warmup_updates
            for group in optimizer.param_groups:
                if group.get("name") == "actor":
                    group["lr"] = 0.0 if warmup else t.lr_actor
            stats = update(loss, optimizer, modules, batch, t)
            collector.update_policy_weights_()

            toc = time.perf_counter()
            elapsed, tic = toc - tic, toc
            counters["updates"] += 1
            counters["episodes"] += n_eps
            counters["frames"] += airspace_steps
            counters["aircraft_steps"] += aircraft_steps
            counters["wall_time_s"] += elapsed
            # Last finished episodes' means stay logged until newer episodes finish.
            episode_means = tracker.pop_means() or episode_means
            metrics = {**stats, **episode_means,
                       "episodes": counters["episodes"],
                       "aircraft_steps_per_s": aircraft_steps / elapsed,
                       "airspace_steps_per_s": airspace_steps / elapsed,
                       "mean_aircraft_present": aircraft_steps / airspace_steps}
            se = t.safety_eval
            if se.every and counters["updates"] % se.every == 0:
                from marl_atc.training.safety_eval import safety_eval

                t0 = time.perf_counter()
                metrics.update(safety_eval(modules.actor_net, cfg.obs, se))
                # Counted in the run's wall time, but not in the next update's throughput.
                eval_s = time.perf_counter() - t0
                counters["wall_time_s"] += eval_s
                tic += eval_s
                metrics["safety/eval_s"] = eval_s
            log_scalars(logger, metrics, counters["updates"])
            bar.update(min(_progress(unit, counters), total) - bar.n)
            bar.set_postfix(ret=f"{episode_means.get('episode_return_per_aircraft', 0.0):.2f}",
                            crashes=f"{episode_means.get('crashed_aircraft_per_episode', 0.0):.1f}",
                            refresh=False)
            if counters["updates"] % cfg.checkpoint_every == 0:
                checkpoint(LAST)
                log.info("update %d: %d episodes, %d aircraft-steps, %.0f s; %s",
                         counters["updates"], counters["episodes"], counters["aircraft_steps"],
                         counters["wall_time_s"], _summary(metrics))
            if _budget_reached(cfg, counters):
                break
    finally:
        bar.close()
        collector.shutdown()
    return metrics
