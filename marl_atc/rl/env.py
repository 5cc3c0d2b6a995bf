"""TorchRL face of the batched simulator: :class:`AirspaceGraphEnv`.

Layout (see :mod:`marl_atc.rl.keys`): the ``"aircraft"`` group has batch shape ``[B, M]``
(airspaces × fixed slots), the root has ``[B]``.  Per-slot entries of a step (reward,
terminated, truncated under ``"next"``) belong to the aircraft present at the step's *start*
(root ``("aircraft", "mask")``); a newcomer spawned during the step shows up only in the next
state (``("next", "aircraft", "mask")`` True, reward 0 in that row).  The core never reuses a
slot freed in the same step, so a leaver's terminal transition and a newcomer never share a row.

Seeding: ``set_seed(s)`` gives airspace ``b`` the generator ``SeedSequence([s, b])``;
``set_seeds([s_0, …, s_{B-1}])`` (or ``seed=[…]`` in the constructor) gives airspace ``b``
``SeedSequence([s_b, 0])``, i.e. exactly the traffic of a single-airspace env seeded with
``s_b``.  Seeds take effect at the next reset; later episodes continue each airspace's stream.
Both seed the task's observation noise alike (:meth:`marl_atc.task.Task.seed`; only a noisy
``obs`` builds generators).
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from marl_atc.sim import N_ACTIONS, BatchedAirspace, ObsSpec, SimConfig
from marl_atc.sim import snapshot as sim_snapshot
from marl_atc.sim.traffic import traffic_mode
from marl_atc.task import Task, TaskConfig

from .keys import CRASH_EVENTS_KEY, GROUP, N_AIRCRAFT_KEY
from .specs import graph_specs


def default_max_slots(config: SimConfig) -> int:
    """Slots per airspace that never make a pair wait (training) or rarely (Poisson): the
    traffic mode's ``slot_capacity`` (:mod:`marl_atc.sim.traffic`).

    - ``training``: ``2 · max_concurrent``.  At most ``max_concurrent`` aircraft fly at once, and
      in the worst step all of them leave (their slots are blocked for that step) while as many
      newcomers enter, so ``2 · max_concurrent`` slots always suffice.
    - ``scenario``: the number of scenario aircraft (each takes one slot at most once).
    - ``poisson``: no cap exists; ``64 · ceil(density)`` (≥ 64) leaves headroom over the maxima
      measured on 24-hour days (``POISSON_SLOTS_PER_DENSITY``).  A pair that finds no slot
      waits, which changes the traffic, so give ``max_slots`` explicitly for denser days.
    """
    return traffic_mode(config.traffic).slot_capacity(config.airspace)


def _t(array: np.ndarray, dtype: torch.dtype | None = None) -> torch.Tensor:
    # Callers pass freshly computed arrays only: the core mutates its own state in place, and a
    # shared buffer would silently rewrite tensors already stored in a rollout.
    tensor = torch.from_numpy(np.ascontiguousarray(array))
    return tensor if dtype is None else tensor.to(dtype)


class AirspaceGraphEnv(EnvBase):
    """``B`` independent airspaces of :class:`~marl_atc.sim.BatchedAirspace` as one TorchRL env.

    Args:
        config: simulation config (default :class:`SimConfig`); copied with
            ``grow_slots=False`` and ``initial_slots=max_slots`` so ``M`` is fixed.
        n_airspaces: ``B``, the env's ``batch_size`` is ``[B]``.
        max_slots: ``M``; default :func:`default_max_slots`.
        device: where the tensors are put (the core itself runs on the CPU in numpy).
        seed: an int (see :meth:`set_seed`) or ``B`` ints (see :meth:`set_seeds`).
        task: the observation settings and the reward (:class:`~marl_atc.task.TaskConfig`,
            default the paper's: 9 own features, eq. 6-9); the ``("aircraft", "observation")``
            width is ``task.obs.dim``, bounded by ``task.obs.bounds(airspace)`` as the
            PettingZoo face's space.
        obs: shorthand for ``task=TaskConfig(obs=obs)`` (not with ``task``).

    Partial resets go through the root ``"_reset"`` ``[B, 1]`` entry (TorchRL's auto-reset
    writes it from the root ``"done"``); the nested per-slot ends never reset anything.
    """

    def __init__(self, config: SimConfig | None = None, n_airspaces: int = 1,
                 max_slots: int | None = None, device="cpu",
                 seed: int | Sequence[int] | None = None, obs: ObsSpec | None = None,
                 task: TaskConfig | None = None):
        config = config if config is not None else SimConfig()
        if obs is not None and not isinstance(obs, ObsSpec):
            raise TypeError(f"obs must be an ObsSpec or None, got {type(obs).__name__}")
        if task is not None and obs is not None:
            raise TypeError("give the observation settings in task=TaskConfig(obs=...), not "
                            "also as obs=")
        self.task = Task(copy.deepcopy(task) if task is not None else TaskConfig(
            obs=obs if obs is not None else ObsSpec()))
        obs = self.task.config.obs
        if max_slots is None:
            max_slots = default_max_slots(config)
        if max_slots < 2:
            raise ValueError(f"max_slots must be >= 2, got {max_slots}")
        super().__init__(device=device, batch_size=torch.Size([n_airspaces]))
        self.sim_config = dataclasses.replace(config, initial_slots=int(max_slots),
                                              grow_slots=False)
        self.sim = BatchedAirspace(self.sim_config, n_airspaces)
        self.n_airspaces = n_airspaces
        self.n_slots = int(max_slots)
        self.obs = obs
        self.obs_dim = obs.dim
        specs = graph_specs((n_airspaces,), self.n_slots, self.obs_dim, N_ACTIONS, self.device,
                            root_counters=(N_AIRCRAFT_KEY, CRASH_EVENTS_KEY),
                            obs_bounds=obs.bounds(self.sim_config.airspace))
        self.observation_spec = specs["observation"]
        self.full_action_spec = specs["action"]
        self.full_reward_spec = specs["reward"]
        self.full_done_spec = specs["done"]
        # Episode flags persist until the airspace is reset (the core freezes a finished one).
        self._ep_terminated = np.zeros(n_airspaces, bool)
        self._ep_truncated = np.zeros(n_airspaces, bool)
        if seed is not None:
            if isinstance(seed, (int, np.integer)):
                self.set_seed(int(seed))
            else:
                self.set_seeds(seed)

    # ------------------------------------------------------------------ seeding
    def _set_seed(self, seed: int | None) -> None:
        """Airspace ``b`` draws from ``SeedSequence([seed, b])`` from its next reset on (its
        observation noise from ``SeedSequence([seed, OBS_NOISE_STREAM, b])``)."""
        self.sim.seed(seed=seed)
        self.task.seed(self.n_airspaces, seed=seed)

    def set_seeds(self, seeds: Sequence[int]) -> None:
        """Airspace ``b`` draws from ``SeedSequence([seeds[b], 0])``: the same traffic as a
        single-airspace env after ``set_seed(seeds[b])``.  Takes effect at the next reset."""
        seeds = [int(s) for s in seeds]
        if len(seeds) != self.n_airspaces:
            raise ValueError(f"need {self.n_airspaces} seeds, got {len(seeds)}")
        self.sim.seed(seeds=seeds)
        self.task.seed(self.n_airspaces, seeds=seeds)

    # ------------------------------------------------------------------ resume
    def snapshot(self) -> dict:
        """This env's state mid-episode as plain data (numpy arrays, no tensors): the simulator
        (:func:`marl_atc.sim.snapshot.snapshot`) and the episode end flags.  With
        :meth:`restore`, an env of the same config continues exactly from here."""
        return {"sim": sim_snapshot.snapshot(self.sim), "task": self.task.state_dict(),
                "episode_terminated": self._ep_terminated.copy(),
                "episode_truncated": self._ep_truncated.copy()}

    def restore(self, snap: dict) -> None:
        """Continue from :meth:`snapshot` ``snap`` (taken from an env of the same config and
        ``B``); the next step is the one that followed the snapshot."""
        sim_snapshot.restore(self.sim, snap["sim"])
        self.task.load_state_dict(snap["task"])
        self._ep_terminated[:] = snap["episode_terminated"]
        self._ep_truncated[:] = snap["episode_truncated"]

    # ------------------------------------------------------------------ data
    def _state(self, done: dict[str, np.ndarray]) -> TensorDictBase:
        """The current state of every airspace plus the given end flags."""
        sim = self.sim
        b, m = self.n_airspaces, self.n_slots
        a_all, a_c1, a_c2 = sim.adjacency()
        group = {
            "observation": _t(self.task.observe(sim)),
            "mask": _t(sim.present.copy()),
            "action_mask": _t(sim.action_mask()),
            "adj_all": _t(a_all), "adj_c1": _t(a_c1), "adj_c2": _t(a_c2.copy()),
        }
        for key in ("done", "terminated", "truncated"):
            group[key] = _t(done[key]).view(b, m, 1)
        root = {
            GROUP: TensorDict(group, batch_size=[b, m]),
            N_AIRCRAFT_KEY: _t(sim.present.sum(axis=1, dtype=np.int64)).view(b, 1),
            CRASH_EVENTS_KEY: _t(sim.crash_events.copy()).view(b, 1),
            "terminated": _t(self._ep_terminated.copy()).view(b, 1),
            "truncated": _t(self._ep_truncated.copy()).view(b, 1),
        }
        root["done"] = root["terminated"] | root["truncated"]
        td = TensorDict(root, batch_size=[b])
        return td if self.device == torch.device("cpu") else td.to(self.device)

    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None:
            reset = tensordict.get("_reset", None)
            if reset is not None:
                mask = reset.reshape(self.n_airspaces).cpu().numpy().astype(bool)
        if mask is None:
            mask = np.ones(self.n_airspaces, bool)
        if mask.any():
            self.sim.reset(mask=mask)
            self.task.sync(self.sim)
            self._ep_terminated[mask] = False
            self._ep_truncated[mask] = False
        no_end = np.zeros((self.n_airspaces, self.n_slots), bool)
        return self._state({"done": no_end, "terminated": no_end, "truncated": no_end})

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict.get((GROUP, "action")).detach().cpu().numpy()
        self.task.begin_step(self.sim)
        res = self.sim.step(actions.astype(np.int64, copy=False))
        reward = self.task.rewards(self.sim, res)
        self._ep_terminated |= res.episode_terminated
        self._ep_truncated |= res.episode_truncated
        term, trunc = res.terminated, res.truncated
        td = self._state({"done": term | trunc, "terminated": term, "truncated": trunc})
        reward = _t(reward, torch.float32).view(self.n_airspaces, self.n_slots, 1)
        td.set((GROUP, "reward"), reward.to(self.device))
        return td
