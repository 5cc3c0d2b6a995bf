"""Registration with PettingZoo's environment registry (PettingZoo ≥ 1.27 has one).

Importing :mod:`marl_atc.env` registers :data:`ENV_ID` in both of PettingZoo's registries, so
after ``import marl_atc.env``::

    pettingzoo.make("parallel", "marl_atc/Airspace-v0", density=1.5, traffic="poisson")
    pettingzoo.make("aec", "marl_atc/Airspace-v0")

work, as does :func:`make` here (no PettingZoo import needed at the call site).  PettingZoo's
``make(..., max_cycles=n)`` reaches the environment as ``step_limit=n``.
"""

from __future__ import annotations

from typing import Any

import pettingzoo

#: Versioned id, ``namespace/Name-vN`` as PettingZoo and Gymnasium spell it.
ENV_ID = "marl_atc/Airspace-v0"

_ENTRY_POINTS = {"parallel": "marl_atc.env.factory:parallel_env",
                 "aec": "marl_atc.env.factory:aec_env"}


def register() -> None:
    """Register :data:`ENV_ID` (idempotent: an existing entry is left alone)."""
    registries = {"parallel": pettingzoo.parallel_registry, "aec": pettingzoo.aec_registry}
    for env_type, entry_point in _ENTRY_POINTS.items():
        if ENV_ID not in registries[env_type]:
            pettingzoo.register(env_type, ENV_ID, entry_point=entry_point)


def make(env_id: str = ENV_ID, env_type: str = "parallel", **kwargs: Any):
    """``pettingzoo.make(env_type, env_id, **kwargs)`` after making sure we are registered."""
    register()
    return pettingzoo.make(env_type, env_id, **kwargs)
