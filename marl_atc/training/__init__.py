"""Training of the graph actor-critic (A2C with GAE, optionally PPO) on the batched airspace env.

``train(cfg)`` runs a whole training job; the checkpoint helpers live in
``marl_atc.training.checkpoint`` and import nothing heavy, so evaluation code can use
``load_actor`` without pulling in the collector machinery.
"""

from __future__ import annotations

from typing import Any

from marl_atc.training.checkpoint import load_actor, load_checkpoint, save_checkpoint

__all__ = ["load_actor", "load_checkpoint", "save_checkpoint", "train"]


def __getattr__(name: str) -> Any:
    # Lazy: the training loop imports torchrl collectors/objectives, which eval does not need.
    if name == "train":
        from marl_atc.training.loop import train

        return train
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
