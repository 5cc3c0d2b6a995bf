"""Training of the graph actor-critic (A2C with GAE, optionally PPO) on the batched airspace env.

``train(cfg)`` runs a whole training job, ``Trainer`` is the run as an object
(:mod:`marl_atc.training.trainer`; both imported lazily: they pull in TorchRL's collectors); the
job's typed config is :mod:`marl_atc.training.config`.  The checkpoint format - written, read
and exported - is :mod:`marl_atc.checkpoint`, which evaluation reads without any training code.
"""

from __future__ import annotations

from typing import Any

from marl_atc.checkpoint import export_policy, save_checkpoint

__all__ = ["Trainer", "export_policy", "save_checkpoint", "train"]


def __getattr__(name: str) -> Any:
    # Lazy: the trainer imports torchrl collectors/objectives, which eval does not need.
    if name in ("train", "Trainer"):
        from marl_atc.training import trainer

        return getattr(trainer, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
