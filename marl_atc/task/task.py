"""A task over the simulator: what each aircraft observes and what it is rewarded, computed from
the simulator's state after each step, as a VMAS scenario computes its observations and rewards
from the world its simulator steps.

The simulator (:class:`~marl_atc.sim.core.BatchedAirspace`) knows nothing of rewards: its step
reports what happened (crashes, exits, goal flags, the actions that applied).  A face (the
PettingZoo env, the TorchRL env) holds one :class:`Task` beside its simulator and calls, around
every step::

    task.begin_step(sim)            # what the reward needs from the step's start
    result = sim.step(actions)
    reward = task.rewards(sim, result)

and :meth:`Task.sync` after every ``sim.reset`` and after a step whose rewards it does not
need.  The task keeps Φ of the last update (the shaping potential) as its state, saved by
:meth:`Task.state_dict`.

Observation noise (``TaskConfig.obs`` with surveillance noise, ``ObsSpec.noisy``): the task
also holds one ``np.random.Generator`` per airspace for it, never the simulator's, so the
physics, records and metrics fly exactly as without noise.  The faces seed them when they seed
the simulator (:meth:`Task.seed`: airspace b gets ``SeedSequence([seed, OBS_NOISE_STREAM, b])``,
or ``SeedSequence([seeds[b], OBS_NOISE_STREAM, 0])`` - the simulator's entropy with the stream
tag, so ``seeds=[s]`` equals ``seed=s`` with B = 1); an unseeded task draws fresh entropy at its
first noisy observation, and later episodes continue each airspace's stream.  A task whose
observation is noiseless constructs and draws from no generator at all.
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any

import numpy as np

from . import terms
from .config import RewardConfig, TaskConfig

if TYPE_CHECKING:
    from marl_atc.sim.core import BatchedAirspace, StepResult

__all__ = ["OBS_NOISE_STREAM", "Task"]

#: Mixed into the seeds of the observation-noise generators (:meth:`Task.seed`), so that they
#: never coincide with the simulator's own (``SeedSequence([seed, b])``).
OBS_NOISE_STREAM = 7_301


class Task:
    """The reward and observation of ``config`` (default: the paper's) over simulators of
    ``sim``'s config; ``phi`` ``[B, M]`` is Φ of every slot at the last update."""

    def __init__(self, config: TaskConfig | None = None):
        self.config = config if config is not None else TaskConfig()
        self.config.validate()
        self.phi = np.zeros((0, 0))
        self._consts: tuple[tuple, terms.TermConstants] | None = None
        self._n_conf0: np.ndarray | None = None
        self._z0_m: np.ndarray | None = None
        self._done_any = False
        # Observation noise: the seed rows of the next generators, and the generators (built
        # at the first noisy observation, one per airspace; None while the observation has
        # no noise).
        self._noise_entropy: list[list[int]] | None = None
        self.obs_rngs: list[np.random.Generator] | None = None

    @property
    def reward(self) -> RewardConfig:
        """The reward's settings."""
        return self.config.reward

    def _constants(self, sim: BatchedAirspace) -> terms.TermConstants:
        # the config may be edited in place between steps (as the simulator's): key on values
        key = (tuple(vars(self.reward).values()), tuple(vars(sim.config.airspace).values()))
        if self._consts is None or self._consts[0] != key:
            self._consts = (key, terms.TermConstants(self.reward, sim.config.airspace))
        return self._consts[1]

    def sync(self, sim: BatchedAirspace) -> None:
        """Φ of ``sim``'s current state: after ``sim.reset`` (every airspace: Φ is a function
        of the state, so the others' is unchanged), or after a step whose rewards are not
        needed."""
        self.phi = terms.phi(sim.state, sim.config, self.reward, self._constants(sim))

    def begin_step(self, sim: BatchedAirspace) -> None:
        """Note what the reward needs from the step's start: the conflict counts (for the LoS
        penalty), the altitudes (for the vertical-closing cost) and whether some airspace is
        frozen."""
        c = self._constants(sim)
        self._n_conf0 = sim.n_conflicts.copy() if c.rew.los_cost else None
        self._z0_m = sim.state.z_m.copy() if c.rew.closing_cost else None
        self._done_any = bool(np.count_nonzero(sim.done))

    def rewards(self, sim: BatchedAirspace, res: StepResult) -> np.ndarray:
        """r ``[B, M]`` of the step ``res`` just flown by ``sim`` (after :meth:`begin_step`), per
        slot of the aircraft present at its start; Φ moves on to the new state."""
        c = self._constants(sim)
        m = sim.n_slots
        self.phi = terms.grown_slots(self.phi, m)   # slots that grew were empty (Φ = 0)
        # Φ(s) is 0 in slots that were empty (phi is refreshed with Φ at every update)
        phi_before = np.where(res.was_present, self.phi, c.zero) if self._done_any else self.phi
        any_crash = bool(np.count_nonzero(res.crashed))
        gone_any = any_crash or bool(np.count_nonzero(res.exited))
        maneuvered = res.actions != 0 if c.rew.maneuver_cost else c.zero
        bad_exit = res.exited & ~res.goal if c.rew.exit_cost and gone_any else c.zero
        if c.rew.closing_cost:
            flew = res.was_present & sim.state.present & ~res.spawned
            closed = terms.closing(sim.state, self.reward, sim.config.airspace, self._z0_m, flew)
        else:
            closed = c.zero
        reward, self.phi = terms.rewards(
            sim.state, sim.config, self.reward, c, phi_before,
            (res.was_present, res.was_controllable, res.goal),
            res.crashed if any_crash else None, self._n_conf0, (maneuvered, bad_exit), closed)
        return reward

    def seed(self, n_airspaces: int, seed: int | None = None,
             seeds: list[int] | None = None) -> None:
        """Seed the observation noise of ``n_airspaces`` airspaces as the simulator's
        ``seed(seed=...)`` / ``seed(seeds=...)`` (module docstring); neither: fresh entropy.
        The generators are built at the next noisy observation (none for a noiseless one)."""
        if seeds is not None:
            if len(seeds) != n_airspaces:
                raise ValueError(f"need {n_airspaces} seeds, got {len(seeds)}")
            self._noise_entropy = [[int(s), OBS_NOISE_STREAM, 0] for s in seeds]
        elif seed is not None:
            self._noise_entropy = [[int(seed), OBS_NOISE_STREAM, b] for b in range(n_airspaces)]
        else:
            self._noise_entropy = None
        self.obs_rngs = None

    def _noise_rngs(self, n_airspaces: int) -> list[np.random.Generator]:
        if self.obs_rngs is None or len(self.obs_rngs) != n_airspaces:
            rows = self._noise_entropy
            if rows is None or len(rows) != n_airspaces:
                rows = [None] * n_airspaces
            self.obs_rngs = [np.random.default_rng(np.random.SeedSequence(r)) for r in rows]
        return self.obs_rngs

    def observe(self, sim: BatchedAirspace, departed: np.ndarray | None = None) -> np.ndarray:
        """``[B, M, obs.dim]`` float32: what each slot's aircraft observes
        (:meth:`~marl_atc.sim.obs_spec.ObsSpec.compute`; ``departed`` ``[B, M]``: aircraft that
        just left, observed in their final state), with each airspace's observation noise
        drawn from its generator (:meth:`seed`) when the observation has noise."""
        obs = self.config.obs
        if not obs.noisy:
            return obs.compute(sim, departed)
        return obs.compute(sim, departed, rng=self._noise_rngs(sim.n_airspaces))

    def state_dict(self) -> dict[str, Any]:
        """The task's state (Φ of the last update; the observation-noise generators' states
        once they exist), a copy."""
        state: dict[str, Any] = {"phi": self.phi.copy()}
        if self.obs_rngs is not None:
            state["obs_rngs"] = [copy.deepcopy(g.bit_generator.state) for g in self.obs_rngs]
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`state_dict` ``state``."""
        self.phi = np.array(state["phi"], dtype=float, copy=True)
        self.obs_rngs = None
        if "obs_rngs" in state:
            self.obs_rngs = []
            for s in state["obs_rngs"]:
                bit_generator = getattr(np.random, s["bit_generator"])()
                bit_generator.state = s
                self.obs_rngs.append(np.random.Generator(bit_generator))
