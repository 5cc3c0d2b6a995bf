"""Training of the graph actor-critic (A2C with GAE, optionally PPO) on the batched airspace env.

``train(cfg)`` runs a whole training job (imported lazily: it pulls in TorchRL's collectors);
the job's typed config is :mod:`marl_atc.training.config`, checkpoint writing
:mod:`marl_atc.training.checkpoint`.  Checkpoints are *read* by the policy layer
(:mod:`marl_atc.baselines.checkpoint`: ``load_checkpoint``, ``load_actor``), which evaluation
uses without any training code.
"""

from __future__ import annotations

from typing import Any

from marl_atc.training.checkpoint import export_policy, save_checkpoint

__all__ = ["export_policy", "save_checkpoint", "train"]


def __getattr__(name: str) -> Any:
    # Lazy: the training loop imports torchrl collectors/objectives, which eval does not need.
    if name == "train":
        from marl_atc.training.loop import train

        return train
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
