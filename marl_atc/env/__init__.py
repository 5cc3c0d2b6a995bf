"""PettingZoo face of the airspace simulator; the documentation card is
:mod:`marl_atc.env.airspace`'s docstring.

``parallel_env(**kwargs)`` builds an :class:`AirspaceParallelEnv` (``fixed_agents=True``: a
:class:`FixedAgentParallelEnv`, :mod:`marl_atc.env.fixed_agents`); ``aec_env(**kwargs)`` the same
through ``parallel_to_aec``.  Importing this package registers ``marl_atc/Airspace-v0`` with
PettingZoo's registry (see :mod:`marl_atc.env.registry`).
"""

from .airspace import (
    AGENT_PREFIX,
    INFO_KEYS,
    STATE_FEATURES,
    AirspaceParallelEnv,
    agent_name,
    max_agents,
    parse_action,
)
from .factory import aec_env, parallel_env
from .fixed_agents import FixedAgentParallelEnv
from .options import FLAT_KWARGS, build_config
from .registry import ENV_ID, make, register

register()

__all__ = ["AGENT_PREFIX", "ENV_ID", "FLAT_KWARGS", "INFO_KEYS", "STATE_FEATURES",
           "AirspaceParallelEnv", "FixedAgentParallelEnv", "aec_env", "agent_name",
           "build_config", "make", "max_agents", "parallel_env", "parse_action", "register"]
