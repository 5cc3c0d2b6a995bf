"""Step 4 of :meth:`~marl_atc.sim.core.BatchedAirspace.step`: who leaves, and how episodes end.

An aircraft exits when its horizontal distance from the centre exceeds the radius; exits and
crashes are recorded (:class:`~.records.RecordLog`) and leave their slots, which stay ``freed``
for the rest of the step.  At the step limit the aircraft still present are truncated: recorded,
but kept present so that their last state bootstraps, and the airspace freezes (``done``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .state import SimState
    from .traffic import TrafficMode

__all__ = ["end_episodes", "record", "remove"]


def record(s: SimState, gone: np.ndarray, crashed: np.ndarray, exited: np.ndarray,
           goal: np.ndarray, dt_s: float) -> SimState:
    """Note the final state of the aircraft in ``gone`` ``[B, M]`` in the record log
    (``crashed``, ``exited``, ``goal``: their outcome flags ``[B, M]``); returns ``s``."""
    s.log.note(gone, crashed, exited, goal, s.fbuf, s.ibuf, s.bbuf, s.step_count, dt_s)
    return s


def remove(s: SimState, gone: np.ndarray, crashed: np.ndarray, exited: np.ndarray,
           goal: np.ndarray, any_crash: bool, dt_s: float) -> SimState:
    """Record the aircraft in ``gone`` ``[B, M]`` (exits and crashes), count them, and clear
    their slots and pair state (the caller marks them ``freed``); returns ``s``."""
    record(s, gone, crashed, exited, goal, dt_s)
    s.n_exited += exited.sum(axis=1)
    if any_crash:
        s.n_crashed += crashed.sum(axis=1)
    s.present &= ~gone
    gb, gm = np.nonzero(gone)
    s.pbuf[:, gb, gm, :] = False
    s.pbuf[:, gb, :, gm] = False
    s.in_c2[gb, gm, :] = False
    s.in_c2[gb, :, gm] = False
    s.agent_id[gb, gm] = -1
    return s


def end_episodes(s: SimState, mode: TrafficMode, active: np.ndarray, limit: np.ndarray,
                 was_present: np.ndarray, outcome: tuple[np.ndarray, np.ndarray, np.ndarray],
                 dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Truncation at the step limit (``limit`` ``[B]``) and the ends of episodes of the
    airspaces ``active`` ``[B]``; ``outcome``: the step's ``(crashed, exited, goal)`` ``[B, M]``.
    Returns ``(truncated [B, M], episode_terminated [B])``."""
    limit_any = np.count_nonzero(limit) > 0
    if limit_any:
        truncated = s.present & limit[:, None] & was_present
        if np.count_nonzero(truncated):
            record(s, truncated, *outcome, dt_s)
    else:
        truncated = np.zeros(was_present.shape, bool)
    drained = s.queue_remaining == 0
    if mode.ends_when_empty and np.count_nonzero(drained):
        ep_term = active & ~limit & drained & ~s.present.any(axis=1)
        s.done |= ep_term | limit
    else:
        ep_term = np.zeros(limit.shape, bool)
        if limit_any:
            s.done |= limit
    return truncated, ep_term
