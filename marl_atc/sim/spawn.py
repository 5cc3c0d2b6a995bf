"""Spawning (step 5 of :meth:`~marl_atc.sim.core.BatchedAirspace.step`, and every reset): due
aircraft move from each airspace's queue into free slots of its :class:`~.state.SimState`.

The loop runs over the airspaces where somebody is due (events), never over aircraft; the new
aircraft are then written in one vectorised pass.  A slot freed in this step is not reused in
it (``freed``), so a leaver's last transition and a newcomer never share a slot.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .layout import (
    BOOL_ROW,
    BOOL_SLOTS,
    FLOAT_ROW,
    FLOAT_SLOTS,
    INT_INIT,
    INT_ROW,
    INT_SLOTS,
    SPAWN_DST,
    SPAWN_SRC,
)
from .traffic import ENTRY_TOLERANCE_S, SPAWN_FIELDS

if TYPE_CHECKING:
    from .state import SimState
    from .traffic import TrafficMode

__all__ = ["place", "spawn", "sync_queue"]

_NEVER = np.iinfo(np.int64).max


def sync_queue(s: SimState, b: int, dt_s: float) -> SimState:
    """Refresh airspace ``b``'s queue summary (``queue_remaining``, ``queue_next_time_s`` and
    ``spawn_step``: the smallest step count ``k`` with ``t_next <= k·dt_s + tolerance``, found
    with the same floats as the due test); returns ``s``."""
    q = s.queues[b]
    s.queue_remaining[b] = q.remaining
    t_next = q.table[q.next_index, 0] if q.remaining else np.inf
    s.queue_next_time_s[b] = t_next
    if not np.isfinite(t_next):
        s.spawn_step[b] = _NEVER
        return s
    tol = ENTRY_TOLERANCE_S
    k = max(0, int(np.ceil((t_next - tol) / dt_s)))
    while k * dt_s + tol < t_next:
        k += 1
    while k > 0 and (k - 1) * dt_s + tol >= t_next:
        k -= 1
    s.spawn_step[b] = k
    return s


def spawn(s: SimState, mode: TrafficMode, dt_s: float, grow_slots: bool,
          active: np.ndarray | None, noncompliant_fraction: float = 0.0
          ) -> tuple[SimState, np.ndarray | None]:
    """Move the due aircraft of the airspaces ``active`` ``[B]`` (None: all) into free slots,
    with more slots (:meth:`~.state.SimState.grown`) when ``grow_slots`` and an airspace lacks
    room (else what does not fit waits); each newcomer is non-compliant with probability
    ``noncompliant_fraction`` (:func:`place`).  Returns the state (``s``, or its grown copy)
    and the ``spawned`` mask ``[B, M]`` of its slots, or None when nobody spawned."""
    due = mode.due(s.present, s.queue_remaining, s.spawn_step, s.step_count)
    if active is not None:
        due &= active
    if not np.count_nonzero(due):
        return s, None
    placed = []
    for b in due.nonzero()[0]:
        q = s.queues[b]
        n_new = mode.n_entering(q, s.present[b], s.step_count[b] * dt_s)
        if n_new == 0:
            continue
        free = np.flatnonzero(~s.present[b] & ~s.freed[b])
        if free.size < n_new:
            if grow_slots:
                s = s.grown(max(2 * s.n_slots, s.n_slots + n_new - free.size))
                free = np.flatnonzero(~s.present[b] & ~s.freed[b])
            else:
                n_new = mode.n_fitting(free.size)   # fixed slots (training: pairs together)
                if n_new == 0:
                    continue
        placed.append((np.full(n_new, b), free[:n_new], q.table[q.next_index:q.next_index + n_new],
                       s.n_spawned[b] + np.arange(n_new)))
        s.n_spawned[b] += n_new
        q.next_index += n_new
        sync_queue(s, b, dt_s)
    if not placed:
        return s, None
    bs, slots, rows, ids = (np.concatenate(part) for part in zip(*placed, strict=True))
    place(s, bs, slots, rows, ids, dt_s, noncompliant_fraction)
    spawned = np.zeros((s.n_airspaces, s.n_slots), bool)
    spawned[bs, slots] = True
    return s, spawned


def place(s: SimState, bs: np.ndarray, slots: np.ndarray, rows: np.ndarray,
          agent_ids: np.ndarray, dt_s: float, noncompliant_fraction: float = 0.0) -> SimState:
    """Write new aircraft (queue ``rows`` ``[K, len(SPAWN_FIELDS)]``, ids ``agent_ids`` ``[K]``)
    into the slots ``(bs[k], slots[k])``, entering at the airspace's current step, with no
    pending action and (under an acceleration limit) their entry speed as speed command;
    returns ``s``.

    Non-compliance: only when ``noncompliant_fraction`` > 0, each newcomer's ``noncompliant``
    flag is drawn from its airspace's generator (``s.rngs[b].random(n) < fraction``, the
    newcomers of airspace b in slot order), so the ideal world draws nothing."""
    f = bs * s.n_slots + slots
    fl = s.fbuf.reshape(len(FLOAT_SLOTS), -1)
    fl[SPAWN_DST[:, None], f] = rows[:, SPAWN_SRC].T
    fl[FLOAT_ROW["vz_mps"], f] = 0.0
    fl[FLOAT_ROW["entry_time_s"], f] = s.step_count[bs] * dt_s
    il = s.ibuf.reshape(len(INT_SLOTS), -1)
    il[:, f] = INT_INIT[:, 0]
    il[INT_ROW["pair_id"], f] = rows[:, SPAWN_FIELDS.index("pair")].astype(np.int64)
    il[INT_ROW["agent_id"], f] = agent_ids
    il[INT_ROW["entry_step"], f] = s.step_count[bs]
    bl = s.bbuf.reshape(len(BOOL_SLOTS), -1)
    bl[:, f] = False
    bl[BOOL_ROW["present"], f] = True
    if noncompliant_fraction > 0:
        flags = np.empty(f.size, bool)
        for b in np.unique(bs):                     # events: airspaces with newcomers
            mine = bs == b
            flags[mine] = s.rngs[b].random(np.count_nonzero(mine)) < noncompliant_fraction
        bl[BOOL_ROW["noncompliant"], f] = flags
    if s.delay:
        s.pending_actions[:, bs, slots] = 0
    if s.speed_rows:                                # the speed command: the entry speed
        s.speed_cmd_mps[:, bs, slots] = rows[:, SPAWN_FIELDS.index("speed_mps")]
    s.controllable.reshape(-1)[f] = True
    return s
