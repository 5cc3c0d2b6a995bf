"""Writing checkpoints: atomic save and the evaluation-only export (resume reads them back).

The format (version 1) and the reader - ``load_checkpoint``, ``load_actor`` and the
observation settings' ``obs_spec_from_config`` - live in the policy layer,
:mod:`marl_atc.baselines.checkpoint`, which evaluation uses without any training code; this
module writes what that reader accepts.  Only plain containers, numbers, strings and tensors
are stored, so the reader's ``torch.load(weights_only=True)`` cannot execute code.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from marl_atc.atomic_io import atomic_write
from marl_atc.baselines.checkpoint import FORMAT_VERSION, load_checkpoint

__all__ = ["FORMAT_VERSION", "export_policy", "save_checkpoint"]


def save_checkpoint(path: str | os.PathLike, state: dict[str, Any]) -> Path:
    """Write ``state`` to ``path`` atomically and return the path.

    The data goes to a temporary file in the same directory (same file system, so the final
    ``os.replace`` is atomic) and is fsync-ed first: a run killed mid-write leaves the previous
    checkpoint intact, never a truncated one.
    """
    return atomic_write(path, lambda f: torch.save(state, f))


def export_policy(src: str | os.PathLike, dst: str | os.PathLike, variant: str | None = None
                  ) -> Path:
    """Write a small, evaluation-only copy of checkpoint ``src`` to ``dst`` (atomically).

    Keeps the networks, the config, the counters and the actor spec; drops the optimiser moments,
    the RNG states and the KL anchor's weights (``training.anchor_kl_coef``), most of the file,
    so the copy evaluates (``load_actor``) but cannot resume training.  Marked with
    ``"exported_from"``.  ``variant`` relabels the stored ``config["variant"]`` (the method name
    in evaluation tables), e.g. for an exploratory run configured by command-line overrides
    rather than a ``variant=`` config.
    """
    state = load_checkpoint(src)
    small = {**state, "optimizer": {}, "rng": {}, "exported_from": str(src)}
    small.pop("anchor", None)
    if variant is not None:
        small["config"] = {**state["config"], "variant": str(variant)}
    return save_checkpoint(dst, small)
