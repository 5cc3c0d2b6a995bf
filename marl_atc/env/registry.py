"""Registration with PettingZoo's environment registry (PettingZoo ≥ 1.27 has one).

Importing :mod:`marl_atc.env` registers :data:`ENV_ID` in both of PettingZoo's registries, so
after ``import marl_atc.env``::

    pettingzoo.make("parallel", "marl_atc/Airspace-v0", density=1.5, traffic="poisson")
    pettingzoo.make("aec", "marl_atc/Airspace-v0")

work, as does :func:`make` here (no PettingZoo import needed at the call site).  PettingZoo's
``make(..., max_cycles=n)`` reaches the environment as ``step_limit=n``.
"""

from __future__ import annotations

import importlib
from typing import Any

import pettingzoo

#: Versioned id, ``namespace/Name-vN`` as PettingZoo and Gymnasium spell it.
ENV_ID = "marl_atc/Airspace-v0"

_ENTRY_POINTS = {"parallel": "marl_atc.env.factory:parallel_env",
                 "aec": "marl_atc.env.factory:aec_env"}


#: PettingZoo < 1.27 has no registry (AgileRL pins 1.26.1; docs/separate_envs.md): then
#: registering is a no-op and :func:`make` calls the entry point itself.
HAS_REGISTRY = hasattr(pettingzoo, "register")


def register() -> None:
    """Register :data:`ENV_ID` (idempotent: an existing entry is left alone; a no-op without
    PettingZoo's registry, :data:`HAS_REGISTRY`)."""
    if not HAS_REGISTRY:
        return
    registries = {"parallel": pettingzoo.parallel_registry, "aec": pettingzoo.aec_registry}
    for env_type, entry_point in _ENTRY_POINTS.items():
        if ENV_ID not in registries[env_type]:
            pettingzoo.register(env_type, ENV_ID, entry_point=entry_point)


def make(env_id: str = ENV_ID, env_type: str = "parallel", **kwargs: Any):
    """``pettingzoo.make(env_type, env_id, **kwargs)`` after making sure we are registered
    (without PettingZoo's registry: the entry point of :data:`ENV_ID` called directly)."""
    if HAS_REGISTRY:
        register()
        return pettingzoo.make(env_type, env_id, **kwargs)
    if env_id != ENV_ID or env_type not in _ENTRY_POINTS:
        raise ValueError(f"unknown environment {env_type!r} / {env_id!r}: this PettingZoo has no "
                         f"registry, and only {ENV_ID!r} ({sorted(_ENTRY_POINTS)}) is served")
    module, name = _ENTRY_POINTS[env_type].split(":")
    return getattr(importlib.import_module(module), name)(**kwargs)
