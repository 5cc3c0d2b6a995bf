"""Training throughput end to end, for GAT and GCN, and the paper's 5000-episode budget.

* End to end: ``marl_atc.training.train(cfg)`` (the public API) with ``training.max_updates``
  set, default ``TrainConfig`` otherwise (A2C, B = 16 airspaces × T = 32 steps per update, CSV
  logger, checkpoints in a temporary directory).  Aircraft-steps/s = the run's
  ``counters["aircraft_steps"]`` (present aircraft in the collected batches) over the CPU time
  of the ``train`` call (the first update, which includes building the env and nets, is part of
  it; the steady rate of the last update is given in the note).
* Phases: the same pieces built with ``marl_atc.training.builders`` (the collector over
  ``AirspaceGraphEnv``, ``compute_advantage``, ``update``) and timed separately, to show where
  an update's time goes.
* Projection of the paper's budget (5000 episodes): the mean number of airspace-steps per
  training episode under a random policy (measured on the core) × 5000 / the measured
  airspace-steps/s.  A trained policy changes episode lengths (fewer crashes: longer), so this is
  an order of magnitude.
"""

from __future__ import annotations

import tempfile
import time

import numpy as np
from common import Result, Timer, check_target, skipped, try_import

SECTION = "training"
PAPER_EPISODES = 5000


def episode_length(n_airspaces: int = 64, seed: int = 0) -> tuple[float, float]:
    """Mean (airspace-steps, aircraft-steps) per training episode, random actions."""
    from marl_atc.sim import BatchedAirspace, SimConfig

    sim = BatchedAirspace(SimConfig(), n_airspaces=n_airspaces)
    sim.reset(seed=seed)
    rng = np.random.default_rng(seed)
    aircraft = 0
    while not sim.done.all():
        aircraft += int(np.count_nonzero(sim.present))
        sim.step(rng.integers(0, 7, size=(n_airspaces, sim.n_slots)))
    return float(sim.step_count.mean()), aircraft / n_airspaces


def end_to_end(layer: str, updates: int, seed: int = 0) -> tuple[float, float, dict]:
    from marl_atc.training import train
    from marl_atc.training.config import TrainConfig

    cfg = TrainConfig(seed=seed)
    cfg.model.layer = layer
    cfg.training.max_updates = updates
    cfg.logger.progress_bar = False
    cfg.checkpoint_every = 10 ** 6
    with tempfile.TemporaryDirectory() as tmp:
        cfg.run_dir = tmp
        with Timer() as t:
            out = train(cfg)
    counters = out["counters"]
    last = out["last_metrics"]
    return t.cpu, t.wall, {"aircraft_steps": counters["aircraft_steps"],
                           "frames": counters["frames"],
                           "last_update_aircraft_steps_per_s": last.get("aircraft_steps_per_s"),
                           "episode_return_per_aircraft": last.get("episode_return_per_aircraft"),
                           "n_airspaces": cfg.training.n_airspaces,
                           "steps_per_batch": cfg.training.steps_per_batch,
                           "torch_threads": cfg.num_threads}


def phases(layer: str, updates: int, seed: int = 0) -> dict[str, float]:
    """CPU seconds per update spent in collection, GAE and the gradient update (the default
    ``TrainConfig`` with ``layer``; :func:`phases_of`)."""
    from marl_atc.training.config import TrainConfig

    cfg = TrainConfig(seed=seed)
    cfg.model.layer = layer
    return phases_of(cfg, updates)


def phases_of(cfg, updates: int) -> dict[str, float]:
    """CPU seconds per update of the training loop's pieces for ``cfg`` (a ``TrainConfig``):
    collection, GAE (with the anchor's logits when ``training.anchor_kl_coef > 0``) and the
    gradient update; the networks warm-start from ``training.init_from`` when set.  Averaged
    over ``updates`` updates after a first one that warms up (allocations, first resets)."""
    import torch

    from marl_atc.rl import keys as K
    from marl_atc.training.builders import (
        build_collector,
        build_env,
        build_loss,
        build_modules,
        build_optimizer,
        frozen_copy,
        warm_start,
    )
    from marl_atc.training.losses import compute_advantage, update

    t = cfg.training
    torch.set_num_threads(cfg.num_threads)
    env = build_env(cfg, cfg.seed)
    obs_dim = int(env.observation_spec[K.OBS_KEY].shape[-1])
    modules = build_modules(cfg.model, obs_dim, 7, airspace=cfg.sim.airspace)
    if t.init_from:
        warm_start(modules, t.init_from, torch.device("cpu"))
    anchor = frozen_copy(modules.actor_net) if t.anchor_kl_coef > 0 else None
    loss = build_loss(t, modules)
    opt = build_optimizer(t, modules)
    collector = build_collector(cfg, lambda: env, modules.policy, reuse_batch=True)
    sums = {"collect": 0.0, "gae": 0.0, "update": 0.0}
    aircraft = 0
    it = iter(collector)
    reward_key = ("next", *K.REWARD_KEY)
    try:
        for k in range(updates + 1):
            c0 = time.process_time()
            batch = next(it)
            c1 = time.process_time()
            if t.reward_scale != 1.0:
                batch.set(reward_key, batch.get(reward_key) * t.reward_scale)
            compute_advantage(loss, batch, t, anchor)
            c2 = time.process_time()
            update(loss, opt, modules, batch, t)
            collector.update_policy_weights_()
            c3 = time.process_time()
            if k:  # the first update warms up (allocations, first episode resets)
                sums["collect"] += c1 - c0
                sums["gae"] += c2 - c1
                sums["update"] += c3 - c2
                aircraft += int(batch.get(K.MASK_KEY).sum())
    finally:
        collector.shutdown()
    out = {k: v / updates for k, v in sums.items()}
    out["aircraft_steps_per_update"] = aircraft / updates
    return out


def _fmt_opt(x) -> str:
    return "-" if x is None else f"{x:.2f}"


def run(quick: bool) -> list[Result]:
    mod, why = try_import("marl_atc.training")
    if mod is None or not hasattr(mod, "train"):
        return [skipped(SECTION, "training aircraft-steps/s", f"marl_atc.training not ready "
                        f"({why or 'no train()'})")]
    updates = 4 if quick else 20
    ep_airspace_steps, ep_aircraft_steps = episode_length(16 if quick else 64)
    results = []
    for layer in ("gat", "gcn"):
        name = f"training end to end ({layer.upper()})"
        try:
            cpu, wall, info = end_to_end(layer, updates)
            ph = phases(layer, 2 if quick else 8)
        except Exception as exc:  # noqa: BLE001 - an unfinished trainer must not stop the suite
            results.append(skipped(SECTION, name, f"{type(exc).__name__}: {exc}"))
            continue
        rate = info["aircraft_steps"] / cpu
        target, met = check_target("training", rate)
        per_update = sum(ph[k] for k in ("collect", "gae", "update"))
        airspace_rate = info["frames"] / cpu
        projected_h = PAPER_EPISODES * ep_airspace_steps / airspace_rate / 3600.0
        results.append(Result(
            section=SECTION, name=name, value=rate, unit="aircraft-steps/s", cpu_s=cpu,
            wall_s=wall, value_wall=info["aircraft_steps"] / wall, target=target, target_met=met,
            note=(f"per update {per_update:.2f} s CPU: collection {ph['collect']:.2f} s, "
                  f"GAE {ph['gae']:.2f} s, update {ph['update']:.2f} s; last update "
                  f"{info['last_update_aircraft_steps_per_s'] or 0:,.0f} aircraft-steps/s (wall); "
                  f"return per aircraft of the last finished episodes "
                  f"{_fmt_opt(info['episode_return_per_aircraft'])} after "
                  f"{info['aircraft_steps']:,} aircraft-steps (learning per sample)"),
            settings={"layer": layer, "updates": updates, "algorithm": "a2c",
                      "n_airspaces": info["n_airspaces"],
                      "steps_per_batch": info["steps_per_batch"],
                      "num_threads": info["torch_threads"]}))
        results.append(Result(
            section=SECTION, name=f"projected 5000-episode budget ({layer.upper()})",
            value=projected_h, unit="h (CPU)",
            note=(f"5000 episodes × {ep_airspace_steps:.0f} airspace-steps "
                  f"({ep_aircraft_steps:.0f} aircraft-steps) per episode under a random policy, "
                  f"at {airspace_rate:,.0f} airspace-steps/s"),
            settings={"layer": layer, "episodes": PAPER_EPISODES}))
    return results
