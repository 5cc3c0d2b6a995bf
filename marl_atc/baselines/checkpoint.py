"""The policy layer's view of a checkpoint: the actor network and its observation settings.

The format itself - what a checkpoint holds, its validated reader ``load_checkpoint`` and its
writers - is :mod:`marl_atc.checkpoint`, which imports neither the policy nor the training
layer; evaluation, ``make_policy`` and analysis scripts read the actor through
:func:`load_actor` here, without any training code.

Observation settings: checkpoints written since :class:`~marl_atc.sim.obs_spec.ObsSpec` exists
store them as ``config["obs"]``; older ones (every checkpoint committed under ``results/`` before
that) kept them inside ``config["sim"]``, the oldest without ``intruder_features``.
:func:`obs_spec_from_config` is the one place that reads either layout.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from marl_atc.checkpoint import FORMAT_VERSION, REQUIRED_KEYS, load_checkpoint
from marl_atc.sim.config import AirspaceConfig
from marl_atc.sim.obs_spec import ObsSpec

__all__ = ["FORMAT_VERSION", "REQUIRED_KEYS", "load_actor", "load_checkpoint",
           "obs_spec_from_config"]

#: The observation settings' keys inside ``config["sim"]`` in checkpoints older than ObsSpec.
_LEGACY_SIM_KEYS = ("n_intruders", "intruder_features", "cpa_lookahead_s")


def obs_spec_from_config(config: Mapping[str, Any]) -> ObsSpec:
    """The :class:`ObsSpec` a checkpoint's actor was trained on, from its stored config.

    Current layout: ``config["obs"]`` (``ObsSpec.to_dict()``).  Legacy layout (checkpoints
    written before ObsSpec): the settings inside ``config["sim"]`` - ``n_intruders`` (absent or
    null: 0), ``intruder_features`` (absent in the oldest, which predate the CPA features:
    ``"basic"``) and ``cpa_lookahead_s`` (then shared with the core; absent: the default).

    Raises:
        ValueError: invalid stored settings, or an ``obs`` entry that is not a mapping; the
            message names the setting.
    """
    obs = config.get("obs")
    if obs is not None:
        if not isinstance(obs, Mapping):
            raise ValueError(f"config['obs'] must be a mapping of observation settings, got "
                             f"{type(obs).__name__}")
        return ObsSpec.from_dict(obs)
    sim = config.get("sim") or {}
    if not isinstance(sim, Mapping):
        raise ValueError(f"config['sim'] must be a mapping, got {type(sim).__name__}")
    legacy = {k: sim[k] for k in _LEGACY_SIM_KEYS if sim.get(k) is not None}
    return ObsSpec.from_dict(legacy)


def _actor_dims(state: dict[str, Any], path: Path) -> tuple[int, int, bool]:
    """``(obs_dim, n_actions, from_spec)``: from ``actor_spec``, else read off the weights."""
    spec = state.get("actor_spec") or {}
    if "obs_dim" in spec and "n_actions" in spec:
        return int(spec["obs_dim"]), int(spec["n_actions"]), True
    # Older/hand-made checkpoints: read the widths off the first and last linear layers.
    weights = [(k, v) for k, v in state["actor"].items() if k.endswith("weight") and v.ndim == 2]
    if not weights:
        raise ValueError(f"{path}: actor state_dict holds no linear layers")
    return int(weights[0][1].shape[1]), int(weights[-1][1].shape[0]), False


def load_actor(path: str | os.PathLike, device: str | torch.device = "cpu"
               ) -> tuple[torch.nn.Module, dict[str, Any]]:
    """Rebuild the trained actor ``GraphNet`` from a checkpoint.

    An ensemble checkpoint (:func:`~marl_atc.checkpoint.export_ensemble`) gives an
    :class:`~marl_atc.models.ensemble.EnsembleActor` of its members.

    Returns:
        ``(actor, config)``: the logits network with its weights loaded, on ``device``, in eval
        mode, and the stored training config dict (:func:`obs_spec_from_config` gives the
        observation settings, ``config["model"]`` the architecture, ``config["density"]`` the
        evaluation day).

    Raises:
        FileNotFoundError: missing file.
        ValueError: corrupt file, wrong format, invalid observation settings, or weights that
            do not fit the stored model / observation width.
    """
    from marl_atc.models import ModelConfig, build_net

    path = Path(path)
    state = load_checkpoint(path, map_location="cpu")
    config = state["config"]
    if not isinstance(config, dict) or not isinstance(config.get("model"), dict):
        raise ValueError(f"{path} is not a marl_atc checkpoint (config has no 'model' dict)")
    try:
        obs = obs_spec_from_config(config)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: invalid observation settings: {err}") from err
    model_cfg = ModelConfig(**config["model"])
    obs_dim, n_actions, from_spec = _actor_dims(state, path)
    if from_spec and obs.dim != obs_dim:
        raise ValueError(f"{path}: the stored observation settings {obs} give {obs.dim} "
                         f"features per aircraft, but the actor takes {obs_dim}")
    # edge_gat's normalising constants are not weights: rebuild it in the run's own airspace.
    airspace = AirspaceConfig(**config.get("sim", {}).get("airspace", {}))
    members = state.get("ensemble") or [state["actor"]]
    nets = []
    for k, weights in enumerate(members):
        net = build_net(obs_dim, n_actions, model_cfg, airspace)
        try:
            net.load_state_dict(weights)
        except RuntimeError as err:
            which = "actor" if len(members) == 1 else f"ensemble member {k}"
            raise ValueError(f"{path}: {which} weights do not match the stored model config: "
                             f"{err}") from err
        nets.append(net.to(device).eval())
    if len(nets) == 1:
        return nets[0], config
    from marl_atc.models import EnsembleActor

    return EnsembleActor(nets).eval(), config
