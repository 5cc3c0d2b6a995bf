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
need.  The task keeps Φ of the last update (the shaping potential) as its only state, saved by
:meth:`Task.state_dict`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from . import terms
from .config import RewardConfig, TaskConfig

if TYPE_CHECKING:
    from marl_atc.sim.core import BatchedAirspace, StepResult

__all__ = ["Task"]


class Task:
    """The reward and observation of ``config`` (default: the paper's) over simulators of
    ``sim``'s config; ``phi`` ``[B, M]`` is Φ of every slot at the last update."""

    def __init__(self, config: TaskConfig | None = None):
        self.config = config if config is not None else TaskConfig()
        self.config.validate()
        self.phi = np.zeros((0, 0))
        self._consts: tuple[tuple, terms.TermConstants] | None = None
        self._n_conf0: np.ndarray | None = None
        self._done_any = False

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
        penalty) and whether some airspace is frozen."""
        c = self._constants(sim)
        self._n_conf0 = sim.n_conflicts.copy() if c.rew.los_cost else None
        self._done_any = bool(np.count_nonzero(sim.done))

    def rewards(self, sim: BatchedAirspace, res: StepResult) -> np.ndarray:
        """r ``[B, M]`` of the step ``res`` just flown by ``sim`` (after :meth:`begin_step`), per
        slot of the aircraft present at its start; Φ moves on to the new state."""
        c = self._constants(sim)
        m = sim.n_slots
        if self.phi.shape[1] != m:          # the slots grew: the new ones were empty (Φ = 0)
            self.phi = np.pad(self.phi, ((0, 0), (0, m - self.phi.shape[1])))
        # Φ(s) is 0 in slots that were empty (phi is refreshed with Φ at every update)
        phi_before = np.where(res.was_present, self.phi, c.zero) if self._done_any else self.phi
        any_crash = bool(np.count_nonzero(res.crashed))
        gone_any = any_crash or bool(np.count_nonzero(res.exited))
        maneuvered = res.actions != 0 if c.rew.maneuver_cost else c.zero
        bad_exit = res.exited & ~res.goal if c.rew.exit_cost and gone_any else c.zero
        reward, self.phi = terms.rewards(
            sim.state, sim.config, self.reward, c, phi_before,
            (res.was_present, res.was_controllable, res.goal),
            res.crashed if any_crash else None, self._n_conf0, (maneuvered, bad_exit))
        return reward

    def observe(self, sim: BatchedAirspace, departed: np.ndarray | None = None) -> np.ndarray:
        """``[B, M, obs.dim]`` float32: what each slot's aircraft observes
        (:meth:`~marl_atc.sim.obs_spec.ObsSpec.compute`; ``departed`` ``[B, M]``: aircraft that
        just left, observed in their final state)."""
        return self.config.obs.compute(sim, departed)

    def state_dict(self) -> dict[str, Any]:
        """The task's state (Φ of the last update), a copy."""
        return {"phi": self.phi.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`state_dict` ``state``."""
        self.phi = np.array(state["phi"], dtype=float, copy=True)
