"""RLlib adapter: RLlib's PettingZoo wrapper, told about every aircraft that may appear.

``ray.rllib.env.wrappers.pettingzoo_env.ParallelPettingZooEnv`` builds its spaces and
``possible_agents`` from the agents present at its first ``reset()`` (in training traffic the
first ten aircraft).  PPO with one shared policy still runs on it, but every aircraft that enters
later has no space of its own: ``get_action_space("aircraft_10")`` falls back to the whole
``Dict`` space, so RLlib's random actions (``get_action_space(aid).sample()``, e.g. an off-policy
algorithm's warm-up) are dicts that the environment rejects (``ValueError: invalid action for
'aircraft_10'``), and RLlib's episodes carry no spaces for those agents.
:class:`RLlibAirspaceEnv` adds the (shared) spaces of every name in ``possible_agents`` (the
environment's fixed cap) and exposes the live ``agents`` list; the environment's semantics are
untouched.

Requires ``pip install -e .[rllib]``; nothing else in ``marl_atc`` imports this module::

    from ray.tune.registry import register_env
    from marl_atc.env.rllib import make_rllib_env
    register_env("marl_atc_airspace", make_rllib_env)   # env_config = parallel_env kwargs

One RLlib behaviour to know (``MultiAgentEpisode.add_env_step``, not changed here): once every
aircraft of an episode is done and at least one of them terminated (exit or crash), RLlib
declares the whole episode terminated and marks the aircraft truncated at the step limit as
terminated too, so their last value is not bootstrapped.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

from .airspace import AirspaceParallelEnv
from .factory import parallel_env

__all__ = ["RLlibAirspaceEnv", "make_rllib_env"]


class RLlibAirspaceEnv(ParallelPettingZooEnv):
    """``ParallelPettingZooEnv`` over an airspace env with spaces for all ``possible_agents``."""

    def __init__(self, env: AirspaceParallelEnv):
        super().__init__(env)
        self.possible_agents = list(env.possible_agents)
        self.observation_spaces = {a: env.observation_space(a) for a in self.possible_agents}
        self.action_spaces = {a: env.action_space(a) for a in self.possible_agents}
        self.observation_space = gym.spaces.Dict(self.observation_spaces)
        self.action_space = gym.spaces.Dict(self.action_spaces)

    @property
    def agents(self) -> list[str]:
        """The aircraft in the sector now (the wrapped env's ``agents``)."""
        env = self.__dict__.get("par_env")  # unset while RLlib's base __init__ runs
        return list(env.agents) if env is not None else []

    @agents.setter
    def agents(self, value: list[str]) -> None:
        # RLlib's base class assigns a static list; the live list comes from the wrapped env.
        pass


def make_rllib_env(env_config: dict[str, Any] | None = None) -> RLlibAirspaceEnv:
    """Env creator for ``ray.tune.registry.register_env``: ``parallel_env(**env_config)``."""
    return RLlibAirspaceEnv(parallel_env(**dict(env_config or {})))
