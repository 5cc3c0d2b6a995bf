"""Per-update metrics: episode statistics from collected batches, and TorchRL logger set-up.

Episode statistics are per *airspace episode* (root ``done``), accumulated across batches since
an episode spans many of them:

* ``episode_return_per_aircraft``: the episode's summed reward of all its aircraft, divided by the
  number of aircraft that finished in it (exited, crashed or truncated) - the mean return of one
  aircraft, in the env's reward units (unscaled);
* ``crashed_aircraft_per_episode``: aircraft removed by a crash (the no-action policy crashes all
  30 of a training episode); ``crash_events_per_episode`` counts collisions (the env's
  ``crash_events`` counter; half the crashed aircraft if the env has none);
* ``conflict_aircraft_steps_per_episode``: aircraft-steps spent with another aircraft inside C2.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase

from marl_atc.rl import keys as K
from marl_atc.training.config import LoggerConfig

__all__ = ["EpisodeTracker", "log_scalars", "make_logger", "read_csv_scalar",
           "trim_csv_scalars"]

_STATS = ("return", "aircraft", "crashed", "conflict_steps", "steps")


class EpisodeTracker:
    """Accumulate per-airspace sums over the steps of ``[B, T]`` batches, emit finished episodes.

    Args:
        n_envs: number of airspaces ``B``.
        crash_reward: per-step reward at or below which a terminated aircraft counts as crashed
            (the crash reward dominates shaping terms, docs/model.md §5); used when the env does not
            report crashes itself.
    """

    def __init__(self, n_envs: int, crash_reward: float) -> None:
        self.n_envs = n_envs
        self.crash_threshold = 0.5 * crash_reward
        self.running = {k: torch.zeros(n_envs, dtype=torch.float64) for k in _STATS}
        self.finished: list[dict[str, float]] = []

    def update(self, batch: TensorDictBase) -> int:
        """Consume one ``[B, T]`` batch (rewards unscaled); return the episodes it finished."""
        mask = batch.get(K.MASK_KEY).cpu()                                  # [B, T, M]
        nxt = batch.get("next")
        reward = nxt.get(K.REWARD_KEY).squeeze(-1).cpu().double()           # [B, T, M]
        slot_done = nxt.get(K.DONE_KEY).squeeze(-1).cpu() & mask
        term = nxt.get(K.TERMINATED_KEY).squeeze(-1).cpu() & mask
        crashed = term & (reward <= self.crash_threshold)
        next_mask = nxt.get(K.MASK_KEY).cpu()
        in_c2 = nxt.get(K.ADJ_C2_KEY).cpu().any(-1) & next_mask
        per_step = {
            "return": torch.where(mask, reward, 0.0).sum(-1),
            "aircraft": slot_done.sum(-1).double(),
            "crashed": crashed.sum(-1).double(),
            "conflict_steps": in_c2.sum(-1).double(),
            "steps": torch.ones(mask.shape[:2], dtype=torch.float64),
        }
        ep_done = nxt.get(K.EPISODE_DONE_KEY).reshape(mask.shape[:2]).cpu()  # [B, T]
        # The env's own per-episode collision counter, when it reports one.
        events = nxt.get(K.CRASH_EVENTS_KEY, None)
        events = None if events is None else events.reshape(mask.shape[:2]).cpu()
        n_finished = 0
        for t in range(mask.shape[1]):
            for k in _STATS:
                self.running[k] += per_step[k][:, t]
            for b in torch.nonzero(ep_done[:, t]).flatten().tolist():
                self.finished.append(self._emit(b, None if events is None
                                                else float(events[b, t])))
                n_finished += 1
        return n_finished

    def _emit(self, b: int, crash_events: float | None) -> dict[str, float]:
        s = {k: float(v[b]) for k, v in self.running.items()}
        for v in self.running.values():
            v[b] = 0.0
        return {
            "episode_return_per_aircraft": s["return"] / max(s["aircraft"], 1.0),
            "episode_return_total": s["return"],
            "aircraft_per_episode": s["aircraft"],
            "crashed_aircraft_per_episode": s["crashed"],
            "crash_events_per_episode": (s["crashed"] / 2.0 if crash_events is None
                                         else crash_events),
            "conflict_aircraft_steps_per_episode": s["conflict_steps"],
            "episode_length_steps": s["steps"],
        }

    def state_dict(self) -> dict[str, Any]:
        """The episodes in progress (per-airspace sums ``[B]``) and those finished but not yet
        popped, as plain data: a resumed run's tracker continues them."""
        return {"running": {k: v.clone() for k, v in self.running.items()},
                "finished": [dict(e) for e in self.finished]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`state_dict` ``state`` (of a tracker of the same ``n_envs``)."""
        for k, v in state["running"].items():
            self.running[k].copy_(v)
        self.finished = [dict(e) for e in state["finished"]]

    def pop_means(self) -> dict[str, float]:
        """Mean of every statistic over the episodes finished since the last call ({} if none)."""
        if not self.finished:
            return {}
        keys = self.finished[0].keys()
        out = {k: sum(e[k] for e in self.finished) / len(self.finished) for k in keys}
        self.finished = []
        return out


def make_logger(cfg: LoggerConfig, run_dir: str | Path, run_config: dict[str, Any]):
    """A TorchRL logger writing under ``run_dir`` (``None`` for ``backend="none"``).

    TensorBoard and W&B are imported only when selected (extras ``[tensorboard]`` / ``[wandb]``).
    """
    run_dir = str(run_dir)
    if cfg.backend == "none":
        return None
    if cfg.backend == "csv":
        from torchrl.record.loggers.csv import CSVLogger

        return CSVLogger(exp_name=cfg.exp_name, log_dir=run_dir)
    if cfg.backend == "tensorboard":
        from torchrl.record.loggers.tensorboard import TensorboardLogger

        return TensorboardLogger(exp_name=cfg.exp_name, log_dir=run_dir)
    from torchrl.record.loggers.wandb import WandbLogger

    return WandbLogger(exp_name=cfg.exp_name, save_dir=run_dir, project=cfg.project,
                       mode=cfg.wandb_mode, config=run_config)


def read_csv_scalar(run_dir: str | Path, exp_name: str, name: str) -> list[tuple[int, float]]:
    """``[(update, value), ...]`` of one scalar from a CSV log ([] if it was never logged)."""
    path = Path(run_dir) / exp_name / "scalars" / f"{name}.csv"
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return [(int(float(r[0])), float(r[1])) for r in csv.reader(f) if r]


def trim_csv_scalars(run_dir: str | Path, exp_name: str, max_step: int) -> None:
    """Drop CSV rows logged after step ``max_step`` (by a run killed after its last checkpoint),
    so a resumed run appends to a log without duplicated steps."""
    scalars = Path(run_dir) / exp_name / "scalars"
    if not scalars.is_dir():
        return
    for path in scalars.glob("*.csv"):
        with path.open(newline="") as f:
            rows = [r for r in csv.reader(f) if r and int(float(r[0])) <= max_step]
        tmp = path.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as f:
            csv.writer(f).writerows(rows)
        tmp.replace(path)


def log_scalars(logger, scalars: dict[str, float], step: int) -> None:
    """Write finite scalars to ``logger`` (no-op for ``None``)."""
    if logger is None:
        return
    for name, value in scalars.items():
        if value is not None and math.isfinite(value):
            logger.log_scalar(name, value, step=step)
