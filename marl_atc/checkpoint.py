"""The checkpoint format: written, read and exported here, and nowhere else.

A checkpoint is a ``torch.save``-d dict (format version 1)::

    {
      "format_version": 1,
      "actor":     GraphNet state_dict (the logits network, not the TorchRL wrapper),
      "critic":    GraphNet state_dict,
      "optimizer": torch.optim state_dict,
      "rng":       {"torch": ByteTensor, "cuda": [ByteTensor, ...] (on a CUDA machine)},
      "config":    the fully resolved training config as a plain dict
                   (``obs``, ``model``, ``sim``, ``training``, ``density`` ...),
      "counters":  {"episodes", "frames", "aircraft_steps", "updates", "wall_time_s"},
      "actor_spec": {"obs_dim", "n_actions"},
      # optional
      "anchor":    the frozen KL-anchor actor's state_dict (``training.anchor_kl_coef > 0``),
      "resume":    what only continuing the run needs (:mod:`marl_atc.training.trainer`): the
                   phases done, the episode statistics in progress and the state of data
                   collection - the simulator mid-episode (:mod:`marl_atc.sim.snapshot`),
                   traffic queues, each airspace's generator, the collector's carrier,
      "exported_from": the source path of an evaluation-only copy (:func:`export_policy`),
      "ensemble":  the actors of an ensemble, flown as one policy (:func:`export_ensemble`),
      "ensemble_of": their source paths,
    }

Only plain containers, numbers, strings and tensors are stored, so :func:`load_checkpoint` runs
``torch.load`` with ``weights_only=True``: a checkpoint cannot execute code when it is opened.
Every checkpoint committed under ``results/`` is of this version (written before ``resume``
existed; a run resumed from one starts fresh episodes, see the trainer).  The policy layer reads
checkpoints through :func:`load_checkpoint` (``marl_atc.baselines.checkpoint.load_actor``), the
training layer writes them through :func:`training_checkpoint` and :func:`save_checkpoint`; this
module imports neither layer.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from marl_atc.atomic_io import atomic_write

__all__ = ["FORMAT_VERSION", "REQUIRED_KEYS", "export_ensemble", "export_fitted_actor",
           "export_policy", "load_checkpoint",
           "save_checkpoint", "training_checkpoint"]

FORMAT_VERSION = 1
REQUIRED_KEYS = ("format_version", "actor", "critic", "optimizer", "rng", "config", "counters")
#: What an evaluation-only copy drops (:func:`export_policy`): most of the file.
_TRAINING_ONLY = ("anchor", "resume")


def training_checkpoint(*, actor: Mapping[str, torch.Tensor], critic: Mapping[str, torch.Tensor],
                        optimizer: Mapping[str, Any], rng: Mapping[str, Any],
                        config: Mapping[str, Any], counters: Mapping[str, Any],
                        actor_spec: Mapping[str, int],
                        anchor: Mapping[str, torch.Tensor] | None = None,
                        resume: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The checkpoint dict of a training run, in the layout of the module docstring (the
    optional entries only when given)."""
    state: dict[str, Any] = {} if anchor is None else {"anchor": anchor}
    state.update({"format_version": FORMAT_VERSION, "actor": actor, "critic": critic,
                  "optimizer": optimizer, "rng": rng, "config": config,
                  "counters": dict(counters), "actor_spec": dict(actor_spec)})
    if resume is not None:
        state["resume"] = resume
    return state


def save_checkpoint(path: str | os.PathLike, state: dict[str, Any]) -> Path:
    """Write ``state`` to ``path`` atomically and return the path.

    The data goes to a temporary file in the same directory (same file system, so the final
    ``os.replace`` is atomic) and is fsync-ed first: a run killed mid-write leaves the previous
    checkpoint intact, never a truncated one.
    """
    return atomic_write(path, lambda f: torch.save(state, f))


def load_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu"
                    ) -> dict[str, Any]:
    """Load and validate a checkpoint (:func:`save_checkpoint`).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: the file is truncated/corrupt, not a marl_atc checkpoint, or of an unknown
            format version; the message names the path.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # torch raises many types for a damaged zip/pickle
        raise ValueError(f"{path} is not a marl_atc checkpoint or is corrupt/truncated "
                         f"({_load_error_detail(err)})") from err
    if not isinstance(state, dict) or "format_version" not in state:
        raise ValueError(f"{path} is not a marl_atc checkpoint (no format_version entry)")
    if state["format_version"] != FORMAT_VERSION:
        raise ValueError(f"{path} has checkpoint format_version {state['format_version']!r}; "
                         f"this code reads version {FORMAT_VERSION}")
    missing = [k for k in REQUIRED_KEYS if k not in state]
    if missing:
        raise ValueError(f"{path} is not a complete marl_atc checkpoint (missing {missing})")
    return state


def _load_error_detail(err: BaseException) -> str:
    """One line saying why ``torch.load`` failed.  Torch's own messages run to several lines
    and, for unreadable pickle data, advise ``weights_only=False``, which is no cure for a
    damaged file (and would let a file execute code)."""
    if isinstance(err, EOFError):
        return "EOFError: the file ends early (empty or truncated)"
    lines = [s.strip() for s in str(err).splitlines() if s.strip()]
    for k, line in enumerate(lines):
        if "WeightsUnpickler error:" in line:
            rest = line.split("WeightsUnpickler error:", 1)[1].strip()
            if not rest and k + 1 < len(lines):
                rest = lines[k + 1]
            return f"{type(err).__name__}: unreadable pickle data: {rest}"[:300]
    first = lines[0].split(". ")[0] if lines else ""
    return f"{type(err).__name__}: {first}"[:300]


def export_policy(src: str | os.PathLike, dst: str | os.PathLike, variant: str | None = None
                  ) -> Path:
    """Write a small, evaluation-only copy of checkpoint ``src`` to ``dst`` (atomically).

    Keeps the networks, the config, the counters and the actor spec; drops the optimiser moments,
    the RNG states, the KL anchor's weights (``training.anchor_kl_coef``) and the resume state,
    most of the file, so the copy evaluates (``load_actor``) but cannot resume training.  Marked
    with ``"exported_from"``.  ``variant`` relabels the stored ``config["variant"]`` (the method
    name in evaluation tables), e.g. for an exploratory run configured by command-line overrides
    rather than a ``variant=`` config.
    """
    state = load_checkpoint(src)
    small = _evaluation_copy(state, src)
    if variant is not None:
        small["config"] = {**state["config"], "variant": str(variant)}
    return save_checkpoint(dst, small)


def export_fitted_actor(src: str | os.PathLike, dst: str | os.PathLike,
                        actor: Mapping[str, torch.Tensor], suffix: str, fitted_from: str) -> Path:
    """Write checkpoint ``src`` with its actor replaced by ``actor`` (a state dict fitted from
    it) to ``dst`` (atomically): its variant becomes ``<variant>_<suffix>``, a row name of its
    own in evaluation tables beside the policy it was fitted from, and ``fitted_from`` records
    how."""
    state = load_checkpoint(src)
    state["actor"] = dict(actor)
    state["config"] = {**state["config"],
                       "variant": f"{state['config'].get('variant', 'policy')}_{suffix}"}
    state["fitted_from"] = f"{src}: {fitted_from}"
    return save_checkpoint(dst, state)


def _evaluation_copy(state: dict[str, Any], src: str | os.PathLike) -> dict[str, Any]:
    """``state`` without what only training needs (:data:`_TRAINING_ONLY`, the optimiser and
    RNG states), marked as exported from ``src``."""
    small = {k: v for k, v in state.items() if k not in _TRAINING_ONLY}
    small.update({"optimizer": {}, "rng": {}, "exported_from": str(src)})
    return small


#: What must agree between the members of an ensemble (:func:`export_ensemble`): one network
#: shape, one observation of the world.
_ENSEMBLE_MATCH = ("model", "obs", "sim")


def export_ensemble(srcs: list[str | os.PathLike], dst: str | os.PathLike,
                    variant: str | None = None) -> Path:
    """Write one evaluation-only checkpoint that flies the actors of ``srcs`` together (the
    mean of their logits, :class:`~marl_atc.models.ensemble.EnsembleActor`), atomically.

    The file is the first source's evaluation-only copy (:func:`export_policy`) plus
    ``"ensemble"``: every source's actor weights, in order, and ``"ensemble_of"``: their
    paths.  ``variant`` names the method (default ``<first variant>_ens<K>``).

    Raises:
        ValueError: fewer than two sources, a corrupt source, or sources whose model,
            observation or simulator settings differ (the message names the setting).
    """
    if len(srcs) < 2:
        raise ValueError(f"an ensemble needs two or more checkpoints, got {len(srcs)}")
    states = [load_checkpoint(s) for s in srcs]
    first = states[0]["config"]
    for src, st in zip(srcs[1:], states[1:], strict=True):
        for key in _ENSEMBLE_MATCH:
            if st["config"].get(key) != first.get(key):
                raise ValueError(f"{src}: its {key!r} settings differ from {srcs[0]}'s; "
                                 "an ensemble's members must share them")
    small = _evaluation_copy(states[0], srcs[0])
    name = variant or f"{first.get('variant') or 'paper'}_ens{len(srcs)}"
    small.update({"config": {**first, "variant": str(name)},
                  "ensemble": [st["actor"] for st in states],
                  "ensemble_of": [str(s) for s in srcs]})
    return save_checkpoint(dst, small)
