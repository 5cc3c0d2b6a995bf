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

Two opt-in views for training, both RLlib's conventions (off by default: observations and
rewards are the environment's):

* ``action_mask=True``: each observation becomes RLlib's action-masking dict
  ``{"observations": obs, "action_mask": infos[agent]["action_mask"]}`` (float32, 1 = allowed),
  the observation space ``Dict(action_mask=Box(0, 1, (7,)), observations=Box(...))``, which
  RLlib's ``ActionMaskingTorchRLModule`` (``ray.rllib.examples.rl_modules.classes.
  action_masking_rlm``) reads: an uncontrollable aircraft (which the env lets fly only no-op)
  then samples no-op with probability 1 and gives no policy gradient;
* ``reward_scale=c``: every reward multiplied by ``c`` (PPO's value targets and RLlib's
  ``vf_clip_param`` are in reward units; the safety reward's returns run to hundreds).

Requires ``pip install -e .[rllib]``; nothing else in ``marl_atc`` imports this module::

    from ray.tune.registry import register_env
    from marl_atc.env.rllib import make_rllib_env
    register_env("marl_atc_airspace", make_rllib_env)   # env_config = parallel_env kwargs
    # (plus the adapter's own keys, RLLIB_KEYS: "action_mask", "reward_scale")

Two RLlib behaviours to know (``MultiAgentEpisode.add_env_step``, ray 2.61, not changed here):

* once every aircraft of an episode is done and at least one of them terminated (exit or
  crash), RLlib declares the whole episode terminated and marks the aircraft truncated at the
  step limit as terminated too, so their last value is not bootstrapped;
* it counts "every aircraft" among the aircraft it knew before the step, so a step in which
  the last aircraft in the sector leave and, the environment having skipped the empty sector's
  steps, new ones enter also ends RLlib's episode there: the newcomers are dropped (no
  agent episode of theirs) and the environment is reset (a new day).  It is rare under Poisson 1x
  traffic: the reference run of ``train/rllib_ppo.py`` (results/third-party/) ended 113
  episodes in 76 800 env steps, at most 720 a day (107 days' worth).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

from ..sim.dynamics import N_ACTIONS
from .airspace import AirspaceParallelEnv
from .factory import parallel_env

__all__ = ["MASK_KEY", "OBS_KEY", "RLLIB_KEYS", "RLlibAirspaceEnv", "make_rllib_env"]

#: The keys of RLlib's action-masking observation dict (``ActionMaskingRLModule``'s).
OBS_KEY, MASK_KEY = "observations", "action_mask"
#: The adapter's own ``env_config`` keys (the rest are ``parallel_env`` keyword arguments).
RLLIB_KEYS = ("action_mask", "reward_scale")


class RLlibAirspaceEnv(ParallelPettingZooEnv):
    """``ParallelPettingZooEnv`` over an airspace env with spaces for all ``possible_agents``;
    ``action_mask`` and ``reward_scale`` as in the module docstring."""

    def __init__(self, env: AirspaceParallelEnv, action_mask: bool = False,
                 reward_scale: float = 1.0):
        super().__init__(env)
        self.action_mask, self.reward_scale = bool(action_mask), float(reward_scale)
        self.possible_agents = list(env.possible_agents)
        obs_space = env.observation_space(self.possible_agents[0])
        if self.action_mask:
            obs_space = gym.spaces.Dict({
                MASK_KEY: gym.spaces.Box(0.0, 1.0, (N_ACTIONS,), np.float32),
                OBS_KEY: obs_space})
        self.observation_spaces = dict.fromkeys(self.possible_agents, obs_space)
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

    def _observations(self, obs: dict[str, np.ndarray], infos: dict[str, dict]) -> dict:
        if not self.action_mask:
            return obs
        return {a: {MASK_KEY: infos[a]["action_mask"].astype(np.float32), OBS_KEY: o}
                for a, o in obs.items()}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, infos = super().reset(seed=seed, options=options)
        return self._observations(obs, infos), infos

    def step(self, action_dict):
        obs, rewards, terms, truncs, infos = super().step(action_dict)
        if self.reward_scale != 1.0:
            rewards = {a: r * self.reward_scale for a, r in rewards.items()}
        return self._observations(obs, infos), rewards, terms, truncs, infos


def make_rllib_env(env_config: dict[str, Any] | None = None) -> RLlibAirspaceEnv:
    """Env creator for ``ray.tune.registry.register_env``: ``parallel_env(**env_config)``, with
    the adapter's own keys (:data:`RLLIB_KEYS`) taken out first and given to
    :class:`RLlibAirspaceEnv`."""
    kwargs = dict(env_config or {})
    own = {k: kwargs.pop(k) for k in RLLIB_KEYS if k in kwargs}
    return RLlibAirspaceEnv(parallel_env(**kwargs), **own)
