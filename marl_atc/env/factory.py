"""The constructors of the PettingZoo face: :func:`parallel_env` and :func:`aec_env`, over the
dynamic-agent env (:mod:`marl_atc.env.airspace`, whose docstring is the documentation card) or
the fixed-agent view (:mod:`marl_atc.env.fixed_agents`, which wraps it).  A module of their own,
so that neither view imports the other's constructor."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from ..sim.config import SimConfig
from ..sim.obs_spec import ObsSpec
from .airspace import AirspaceParallelEnv
from .fixed_agents import FixedAgentParallelEnv

__all__ = ["aec_env", "parallel_env"]


def parallel_env(config: SimConfig | None = None, render_mode: str | None = None,
                 obs: ObsSpec | Mapping[str, Any] | None = None, fixed_agents: bool = False,
                 **overrides: Any) -> ParallelEnv:
    """Build the airspace ``ParallelEnv``; arguments as in the card
    (:mod:`marl_atc.env.airspace`'s docstring).

    ``fixed_agents=True`` builds the fixed-agent view instead
    (:class:`marl_atc.env.fixed_agents.FixedAgentParallelEnv`, which also takes ``n_slots=``);
    the default is the dynamic-agent :class:`AirspaceParallelEnv`.
    """
    if not isinstance(fixed_agents, bool):
        raise TypeError(f"fixed_agents must be True or False, got {fixed_agents!r}")
    if fixed_agents:
        return FixedAgentParallelEnv(config=config, render_mode=render_mode, obs=obs,
                                     **overrides)
    return AirspaceParallelEnv(config=config, render_mode=render_mode, obs=obs, **overrides)


def aec_env(config: SimConfig | None = None, render_mode: str | None = None,
            obs: ObsSpec | Mapping[str, Any] | None = None, fixed_agents: bool = False,
            **overrides: Any):
    """The same environment through PettingZoo's ``parallel_to_aec`` (turn-based AEC API)."""
    return parallel_to_aec(parallel_env(config=config, render_mode=render_mode, obs=obs,
                                        fixed_agents=fixed_agents, **overrides))
