"""Fixed-agent view of the airspace env: a constant set of slots instead of aircraft agents.

``marl_atc.parallel_env(..., fixed_agents=True)`` (or :class:`FixedAgentParallelEnv` directly)
for libraries built on a fixed agent set (TorchRL's ``PettingZooWrapper``, BenchMARL, SuperSuit's
parameter-sharing vector env, skrl, AgileRL).  The dynamic-agent env stays the default; the
"Fixed-agent view" section of :mod:`marl_atc.env.airspace`'s card says how episode ends,
truncation and bootstrapping map to those libraries.

Slots.  ``possible_agents`` is ``["slot_0", …, "slot_{N-1}"]`` and ``agents`` equals it from
``reset()`` until the step that ends the episode.  Slot ``k`` is slot ``k`` of the simulator
(``env.sim``, built with ``initial_slots=N, grow_slots=False``), so an aircraft keeps its slot
for its whole life.  ``N`` (``n_slots=``) defaults to the traffic mode's ``slot_capacity``
(:mod:`marl_atc.sim.traffic`): training ``2·max_concurrent`` (20), scenario its aircraft count,
poisson ``64·ceil(density)``.  With fixed slots an entering aircraft that finds no free slot
waits in the queue (as in :class:`marl_atc.rl.AirspaceGraphEnv`): never in training traffic,
rarely in Poisson traffic at the default ``N``; give a larger ``n_slots`` for denser days.

Per slot and step:

* **observation** ``[obs.dim + 1]`` float32: the aircraft's observation (as in the dynamic env)
  followed by ``active`` (index ``-1``, :data:`ACTIVE_INDEX`) = 1; an empty slot observes all
  zeros (``active = 0``).
* **action**: ``Discrete(7)``; ``infos[slot]["action_mask"]`` is the aircraft's mask, only
  action 0 for an empty slot.  An action for an empty slot is checked like any other (a value
  outside 0–6 raises ``ValueError``) and then ignored: the slot has nothing to command, just as an
  uncontrollable aircraft's nonzero action is replaced by 0.  Ignoring, not rejecting, lets
  libraries that sample without masks (SuperSuit, PettingZoo's own API test) drive the env.
* **reward**: the reward of the aircraft that held the slot at the step's start (its last one
  when it left in this step); 0 for a slot that was empty.
* **new life**: an aircraft entering a slot starts a new life there: its first observation is the
  slot's observation (reward 0, as a newcomer's in the dynamic env), ``infos[slot]["entered"]``
  is True and ``infos[slot]["aircraft_id"]`` its id (the dynamic env's ``aircraft_<id>``).
* **an aircraft's end**: when the slot's aircraft exits or crashes the slot stays alive
  (``terminated = truncated = False``); ``infos[slot]`` reports ``ended_aircraft_id``,
  ``ended_terminated`` (exit or crash) and ``ended_truncated`` (step limit), and the
  observation is the empty slot's, or the next aircraft's if one took the slot in the same step
  (possible only when the sector emptied and the env skipped ahead to the next arrival).
* **episode end**: every slot ends in the same step and ``agents`` becomes ``[]``: all
  ``truncated`` when aircraft were still flying or more traffic was due (the step limit), else
  all ``terminated`` (nothing left to fly).  An aircraft flying at the step limit keeps its
  slot's observation (complete: bootstrap from it) and ``ended_truncated`` is True.

``infos[slot]`` always has the same keys (:data:`SLOT_INFO_KEYS`), numeric only, so that
TorchRL's wrapper can stack them: ``action_mask``, ``active``, ``aircraft_id`` (−1 when empty),
``entered``, ``ended_aircraft_id`` (−1 when none), ``ended_terminated``, ``ended_truncated`` and
the dynamic env's physical ``INFO_KEYS`` (zeros, ``controllable=False``, ``pair_id=-1`` when
empty).

``state()`` is ``[N · 11]``: per slot the 9 own features, ``present`` and ``controllable``
(zeros for an empty slot), in slot order.

Per library (tested in ``tests/test_fixed_agents.py`` and ``tests/test_third_party.py``):

* **TorchRL** ``PettingZooWrapper`` (``train/torchrl_mappo.py``): one group ``slot``; the
  infos' ``action_mask`` becomes ``("slot", "action_mask")`` (a ``MaskedCategorical`` over it);
  the episode end is the wrapper's ``done`` (``done_on_any`` and all-done agree); an aircraft's
  exit or crash is not a done, so the script or-s ``info.ended_terminated`` into
  ``("next", "slot", "terminated"/"done")`` before GAE and masks the loss to occupied slots;
  at the step limit ``truncated`` bootstraps.
* **Stable-Baselines3 via SuperSuit** (``train/sb3_ppo.py``): ``pettingzoo_env_to_vec_env_v1``
  makes each slot a vector entry and resets all at the episode end; SuperSuit folds
  ``truncated`` into ``done`` and passes the masks only in the step infos, which plain SB3
  PPO does not read (it samples all 7 actions; the env ignores them for empty slots);
  ``--algo maskable_ppo`` hands them to sb3-contrib's MaskablePPO (``SlotActionMasks``).  The
  script's ``AircraftEnds`` wrapper sets SB3's
  ``TimeLimit.truncated`` from ``ended_truncated`` (bootstrap at the step limit) and marks a
  slot ``done`` at ``ended_terminated`` (its aircraft's return stops there).
  ``concat_vec_envs_v1`` cloudpickles the env, which the simulator supports (its row views are
  re-bound on unpickling).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ..sim.config import SimConfig
from ..sim.dynamics import N_ACTIONS
from ..sim.obs_spec import ObsSpec
from ..sim.observation import OWN_FEATURES, own_feature_bounds
from ..sim.traffic import traffic_mode
from ..task import TaskConfig
from .airspace import (
    AGENT_PREFIX,
    INFO_KEYS,
    STATE_FEATURES,
    AirspaceParallelEnv,
    did_you_mean,
    not_live_error,
    parse_action,
)
from .options import build_config, task_config

__all__ = ["ACTIVE_INDEX", "SLOT_INFO_KEYS", "SLOT_PREFIX", "FixedAgentParallelEnv",
           "default_n_slots", "slot_name"]

SLOT_PREFIX = "slot_"
#: Index of the ``active`` flag in a slot's observation.
ACTIVE_INDEX = -1
#: Keys of ``infos[slot]``, always all present.
SLOT_INFO_KEYS = ("action_mask", "active", "aircraft_id", "entered", "ended_aircraft_id",
                  "ended_terminated", "ended_truncated", *INFO_KEYS)

_ONLY_NO_ACTION = np.zeros(N_ACTIONS, np.int8)
_ONLY_NO_ACTION[0] = 1
_EMPTY_PHYSICAL = {**{key: 0.0 for key in INFO_KEYS}, "controllable": False, "pair_id": -1}


def slot_name(k: int) -> str:
    """PettingZoo name of slot ``k``."""
    return f"{SLOT_PREFIX}{int(k)}"


def default_n_slots(config: SimConfig) -> int:
    """Slots of the fixed view for a validated config: its traffic mode's ``slot_capacity``."""
    return traffic_mode(config.traffic).slot_capacity(config.airspace)


def _aircraft_id(agent: str) -> int:
    return int(agent[len(AGENT_PREFIX):])


class FixedAgentParallelEnv(ParallelEnv):
    """The airspace env with ``N`` constant slot agents; see the module docstring.

    Args:
        config, render_mode, obs, **overrides: as :func:`marl_atc.env.parallel_env` (the env
            card in :mod:`marl_atc.env.airspace`).
        n_slots: ``N``, at least 2; default :func:`default_n_slots`.
    """

    metadata = {"name": "marl_atc_airspace_fixed_v0", "render_modes": ["human", "rgb_array"],
                "render_fps": AirspaceParallelEnv.metadata["render_fps"],
                "is_parallelizable": True}

    def __init__(self, config: SimConfig | None = None, render_mode: str | None = None,
                 obs: ObsSpec | Mapping[str, Any] | None = None, n_slots: int | None = None,
                 task: TaskConfig | None = None, **overrides: Any):
        for key in ("initial_slots", "grow_slots"):
            if key in overrides:
                raise TypeError(f"the fixed-agent view sets {key} itself; give n_slots= instead")
        cfg, reward = build_config(config, **overrides)
        if n_slots is None:
            n_slots = default_n_slots(cfg)
        if isinstance(n_slots, bool) or not isinstance(n_slots, (int, np.integer)) \
                or n_slots < 2:
            raise ValueError(f"n_slots must be an integer >= 2, got {n_slots!r}")
        cfg.initial_slots, cfg.grow_slots = int(n_slots), False
        self.env = AirspaceParallelEnv(config=cfg, render_mode=render_mode,
                                       task=task_config(task, obs, reward))
        self.n_slots = int(n_slots)
        self.render_mode = render_mode
        self.possible_agents = [slot_name(k) for k in range(self.n_slots)]
        self._possible = frozenset(self.possible_agents)
        low, high = self.env.obs.bounds(self.env.config.airspace)
        self._obs_space = spaces.Box(np.append(low, np.float32(0.0)),
                                     np.append(high, np.float32(1.0)),
                                     (self.env.obs.dim + 1,), np.float32)
        self._act_space = spaces.Discrete(N_ACTIONS)
        # PettingZoo's dict convention (skrl and others read these): one shared space per slot
        self.observation_spaces = dict.fromkeys(self.possible_agents, self._obs_space)
        self.action_spaces = dict.fromkeys(self.possible_agents, self._act_space)
        own_lo, own_hi = own_feature_bounds(cfg.airspace)
        self.state_space = spaces.Box(
            np.tile(np.concatenate([own_lo, np.zeros(2, np.float32)]), self.n_slots),
            np.tile(np.concatenate([own_hi, np.ones(2, np.float32)]), self.n_slots),
            (self.n_slots * len(STATE_FEATURES),), np.float32)
        self.agents: list[str] = []
        self._occupant: list[str | None] = [None] * self.n_slots
        self._state = np.zeros((self.n_slots, len(STATE_FEATURES)), np.float32)

    # ------------------------------------------------------------------ delegated
    @property
    def sim(self):
        """The simulator (``BatchedAirspace``, one airspace of ``N`` fixed slots)."""
        return self.env.sim

    @property
    def config(self) -> SimConfig:
        """The validated config (``initial_slots = N``, ``grow_slots = False``)."""
        return self.env.config

    @property
    def obs(self) -> ObsSpec:
        """What each aircraft observes (the slot observation adds ``active``)."""
        return self.env.obs

    @property
    def time_s(self) -> float:
        """Simulated time since reset, in seconds."""
        return self.env.time_s

    @property
    def sim_step(self) -> int:
        """Decision steps simulated in this episode (including skipped empty ones)."""
        return self.env.sim_step

    @property
    def occupants(self) -> dict[str, str | None]:
        """``{slot: dynamic-env agent name or None}`` as of the last ``reset``/``step``."""
        return dict(zip(self.possible_agents, self._occupant, strict=True))

    # ------------------------------------------------------------------ spaces
    def _check_possible(self, agent: str) -> None:
        if agent not in self._possible:
            raise ValueError(f"unknown agent {agent!r}: agents are named {SLOT_PREFIX}<k> with "
                             f"0 <= k < {self.n_slots}")

    def observation_space(self, agent: str) -> spaces.Box:
        """The (shared) slot observation space: the aircraft's bounds and ``active`` in
        [0, 1], ``(obs.dim + 1,)`` float32."""
        self._check_possible(agent)
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Discrete:
        """The (shared) action space: ``Discrete(7)``."""
        self._check_possible(agent)
        return self._act_space

    # ------------------------------------------------------------------ helpers
    def _slot_dicts(self, k: int, obs: dict, infos: dict, ended: str | None,
                    ended_terms: dict, ended_truncs: dict) -> tuple[np.ndarray, dict[str, Any]]:
        """Slot ``k``'s observation ``[obs.dim + 1]`` and info from the dynamic env's dicts."""
        cur = self._occupant[k]
        out = np.zeros(self._obs_space.shape, np.float32)
        info: dict[str, Any] = {"action_mask": _ONLY_NO_ACTION.copy(), "active": cur is not None,
                                "aircraft_id": -1, "entered": False, "ended_aircraft_id": -1,
                                "ended_terminated": False, "ended_truncated": False,
                                **_EMPTY_PHYSICAL}
        if cur is not None:
            out[:-1] = obs[cur]
            out[ACTIVE_INDEX] = 1.0
            info.update(infos[cur])
            info["aircraft_id"] = _aircraft_id(cur)
        if ended is not None:
            info["ended_aircraft_id"] = _aircraft_id(ended)
            info["ended_terminated"] = bool(ended_terms[ended])
            info["ended_truncated"] = bool(ended_truncs[ended])
        n_own = len(OWN_FEATURES)
        self._state[k] = 0.0
        if cur is not None:
            self._state[k, :n_own] = out[:n_own]
            self._state[k, n_own] = 1.0
            self._state[k, n_own + 1] = float(info["controllable"])
        return out, info

    def _occupy(self) -> list[str | None]:
        """The live aircraft of the dynamic env, by slot."""
        occupant: list[str | None] = [None] * self.n_slots
        for agent, k in self.env.aircraft_slots.items():
            occupant[k] = agent
        return occupant

    def _unknown_agent(self, agent: Any) -> ValueError:
        if agent in self._possible:
            why = "the episode is over; call reset()"
        else:
            why = "no such slot" + did_you_mean(agent, self.possible_agents)
        return not_live_error(agent, why)

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode; ``seed`` re-seeds the simulator, ``options`` is ignored."""
        obs_d, info_d = self.env.reset(seed=seed, options=options)
        self._occupant = self._occupy()
        self.agents = list(self.possible_agents) if self.env.agents else []
        obs, infos = {}, {}
        for k, slot in enumerate(self.possible_agents):
            obs[slot], infos[slot] = self._slot_dicts(k, obs_d, info_d, None, {}, {})
            infos[slot]["entered"] = self._occupant[k] is not None
        return obs, infos

    def step(self, actions: dict[str, Any]):
        """Advance one decision step; ``actions`` maps slot names to 0–6 (missing or None: 0).

        Raises ``ValueError`` for a name that is not a live slot or a value outside 0–6 (also
        for an empty slot, whose valid action is then ignored).  Returns
        ``(observations, rewards, terminations, truncations, infos)`` over all slots.
        """
        if actions is None:
            actions = {}
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict {{agent: action}}, got "
                             f"{type(actions).__name__}")
        live = set(self.agents)
        parsed = {}
        for slot, value in actions.items():
            if slot not in live:
                raise self._unknown_agent(slot)
            parsed[slot] = parse_action(slot, value)
        if not self.agents:
            return {}, {}, {}, {}, {}
        before = self._occupant
        inner_actions = {before[k]: parsed.get(slot, 0)
                         for k, slot in enumerate(self.possible_agents) if before[k] is not None}
        obs_d, rew_d, term_d, trunc_d, info_d = self.env.step(inner_actions)
        over = not self.env.agents
        episode_truncated = False
        if over:
            # The dynamic env lists no live aircraft any more; a slot keeps the aircraft that
            # was truncated in it (its final observation is complete).
            self._occupant = [a if a is not None and not term_d[a] else None for a in before]
            still_flying = any(trunc_d.values())
            episode_truncated = still_flying or int(self.env.sim.queue_remaining[0]) > 0
        else:
            self._occupant = self._occupy()
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for k, slot in enumerate(self.possible_agents):
            prev = before[k]
            ended = prev if prev is not None and (term_d[prev] or trunc_d[prev]) else None
            obs[slot], infos[slot] = self._slot_dicts(k, obs_d, info_d, ended, term_d, trunc_d)
            cur = self._occupant[k]
            infos[slot]["entered"] = cur is not None and cur != prev
            rewards[slot] = float(rew_d[prev]) if prev is not None else 0.0
            terms[slot] = over and not episode_truncated
            truncs[slot] = over and episode_truncated
        self.agents = [] if over else list(self.possible_agents)
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        """Global state ``[N · 11]`` float32: per slot its own features, ``present`` and
        ``controllable`` (zeros for an empty slot), as of the last ``reset``/``step``."""
        return self._state.reshape(-1).copy()

    def render(self) -> np.ndarray | None:
        """The dynamic env's frame (aircraft labelled ``aircraft_<id>``); see its ``render``."""
        return self.env.render()

    def close(self) -> None:
        """Close the render window / figure."""
        self.env.close()
