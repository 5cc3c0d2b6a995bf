"""The flown track of chosen aircraft pairs over the last decision step, sampled every ``tick_s``
(0.1 s), for the evaluation's separation measures (:mod:`.severity`, :mod:`.nmac`).

The core keeps the state at decision instants only (every 5 s), but a pair's closest approach
and its entry into a small volume happen between them: two aircraft closing at 500 m/s cover
2.5 km per step, more than ten NMAC radii.  The core's crash check samples each step's motion
at ``tick_s`` for that reason (:mod:`marl_atc.sim.crashes`); it keeps nothing.  So
:class:`FlownTrack` samples, after each step, the relative track of given pairs over it: a
copy of the motion the core flew (``BatchedAirspace.last_motion`` under ``keep_motion``, the
motion its crash check samples, whatever the world: latency, non-compliance, limited response
rates), sampled with :func:`~marl_atc.sim.dynamics.position_at` from the pairs' positions
copied before the step (:meth:`FlownTrack.before_step`).  Nothing of the flight is computed
again here, so a world option cannot make the measurement disagree with the flight.  The
simulation is read, never changed.

The first sample is the pair's state at the step's start, the last one the core's state at its
end (where both aircraft are still present), so decision instants are exactly the core's; the
rebuilt end position is checked against the core's (:data:`TRACK_TOLERANCE_M`), so a change of
the core's flight that this module does not follow fails loudly instead of measuring a wrong
track.  Wind displaces both aircraft of a pair alike (it is uniform over an airspace), so the
relative track is the air track's.  A step flown elsewhere (``ExternalFlight``) cannot be
rebuilt: :mod:`.separation` refuses it.
"""

from __future__ import annotations

import math

import numpy as np

from marl_atc.sim.config import AirspaceConfig
from marl_atc.sim.core import BatchedAirspace, StepResult
from marl_atc.sim.dynamics import position_at

__all__ = ["TRACK_TOLERANCE_M", "FlownTrack", "tick_times_s"]

#: Largest accepted gap (m) between the rebuilt relative end position of a pair and the core's
#: (the rebuild uses the core's own functions: the gap is rounding, ~1e-9 m).
TRACK_TOLERANCE_M = 1e-3

#: The state copied before every step (the motion's inputs and the aircraft's identity).
_FIELDS = ("x_m", "y_m", "z_m", "agent_id")


def tick_times_s(air: AirspaceConfig) -> np.ndarray:
    """``[S + 1]`` sample instants into a step (s): ``0, dt/S, …, dt`` with ``S`` the crash
    check's sub-steps, ``ceil(decision_dt_s / tick_s)``."""
    n_sub = max(1, int(math.ceil(air.decision_dt_s / air.tick_s - 1e-9)))
    return np.linspace(0.0, air.decision_dt_s, n_sub + 1)


class FlownTrack:
    """Rebuilds, after each step, the relative track of aircraft pairs over that step.

    Call :meth:`before_step` right before ``sim.step`` and :meth:`relative` after it.
    """

    def __init__(self, air: AirspaceConfig) -> None:
        self.air = air
        self.times_s = tick_times_s(air)
        self._pre: dict[str, np.ndarray] | None = None

    def before_step(self, sim: BatchedAirspace) -> None:
        """Copy the state the next step starts from, and ask the core to keep the step's
        motion."""
        sim.keep_motion = True
        self._pre = {name: np.array(getattr(sim, name), copy=True) for name in _FIELDS}

    def pre(self, name: str) -> np.ndarray:
        """``[B, M_start]`` field ``name`` of the state at the last step's start."""
        if self._pre is None:
            raise RuntimeError("FlownTrack.before_step was not called before the step")
        return self._pre[name]

    @staticmethod
    def _motion(sim: BatchedAirspace, b: np.ndarray, s: np.ndarray):
        """The last step's motion of the aircraft in slots ``(b, s)`` ``[N]``, each field
        ``[N, 1]`` (ready to sample at ``[1, S + 1]`` instants)."""
        motion = sim.last_motion
        if motion is None:
            raise RuntimeError("FlownTrack: the last step has no motion of the core (not yet "
                               "stepped, or flown by an external simulator)")
        shape = motion.x0_m.shape
        return type(motion)(**{f: np.broadcast_to(getattr(motion, f), shape)[b, s][:, None]
                               for f in motion.__dataclass_fields__})

    def relative(self, sim: BatchedAirspace, res: StepResult, b: np.ndarray, i: np.ndarray,
                 j: np.ndarray) -> np.ndarray:
        """``[K, S + 1, 3]``: position of aircraft j minus aircraft i (m; x, y, z) at the
        instants :attr:`times_s` of the step just flown, for the pairs ``(b, i, j)`` ``[K]``
        of slots whose aircraft both flew it (``res.was_present``).

        Raises:
            ValueError: a pair's aircraft did not both fly the step.
            RuntimeError: the rebuilt end position disagrees with the core's.
        """
        if self._pre is None:
            raise RuntimeError("FlownTrack.before_step was not called before the step")
        b, i, j = (np.asarray(a, np.int64) for a in (b, i, j))
        k = b.size
        if k == 0:
            return np.zeros((0, self.times_s.size, 3))
        if not (res.was_present[b, i].all() and res.was_present[b, j].all()):
            raise ValueError("FlownTrack.relative: every pair's aircraft must have flown the step")
        sub = self._motion(sim, np.concatenate([b, b]), np.concatenate([i, j]))
        x, y, z, _ = position_at(sub, self.times_s[None, :], self.air)
        track = np.stack([x, y, z], axis=-1)           # [2K, S + 1, 3]: the i ends, then the j
        rel = track[k:] - track[:k]
        pre = self._pre
        rel[:, 0] = np.stack([pre[c][b, j] - pre[c][b, i] for c in ("x_m", "y_m", "z_m")], -1)
        # Where both are still present the end sample is the core's own state (its C2 verdict
        # at that instant is then exactly reproduced); the others left at the step's end.
        both = sim.present[b, i] & sim.present[b, j]
        if both.any():
            bb, ii, jj = b[both], i[both], j[both]
            core = np.stack([getattr(sim, c)[bb, jj] - getattr(sim, c)[bb, ii]
                             for c in ("x_m", "y_m", "z_m")], axis=-1)
            gap = np.abs(rel[both, -1] - core).max()
            if not gap <= TRACK_TOLERANCE_M:
                raise RuntimeError(
                    f"the rebuilt track of a pair ends {gap:.3g} m from the core's state: the "
                    "core's flight changed in a way marl_atc.evaluation.flown_track does not "
                    "follow")
            rel[both, -1] = core
        return rel
