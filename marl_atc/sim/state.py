"""The simulator's state: one dataclass of named, shape-documented fields.

:class:`SimState` is everything that :meth:`~marl_atc.sim.core.BatchedAirspace.step` reads and
writes from one step to the next, for ``B`` airspaces of ``M`` aircraft slots: the per-slot and
per-pair arrays, the counters, the traffic still to come, the finished-aircraft records, the pair
module's neighbour list and each airspace's generator.  It holds no cache and no configuration:
the config, the step's constants and the scratch buffers belong to the simulator that steps it.

The stage functions of the step (:mod:`~marl_atc.sim.command`, :mod:`~marl_atc.sim.crashes`,
:mod:`~marl_atc.sim.exits`, :mod:`~marl_atc.sim.spawn`, :mod:`~marl_atc.sim.pairs`) take a
``SimState`` (and the config or constants they need) and return it; the snapshot
(:mod:`~marl_atc.sim.snapshot`) stores it by its field list, with a format version.

Per-slot quantities live in four stacked buffers (rows named by :mod:`~marl_atc.sim.layout`) so
that the step can update row groups in one pass; each row is also a named attribute (``x_m``,
``present``, ``lock`` ...), declared below as a :class:`Row`: a view of the buffer row, so a
write through it is a write into the buffer.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields

import numpy as np

from .dynamics import wrap180_inplace
from .kinematics import dense_geometry
from .layout import (
    ACTUAL,
    BOOL_SLOTS,
    D_HDG,
    DESIRED,
    FLOAT_SLOTS,
    INT_INIT,
    INT_SLOTS,
    PAIR_SLOTS,
    XYZ,
)
from .pair_state import PairState
from .records import RecordLog
from .traffic import SpawnQueue, empty_queue

__all__ = ["BUFFER_SLOTS", "FORMAT_VERSION", "Row", "SimState", "state_names"]

#: Version of the field list; :mod:`~marl_atc.sim.snapshot` refuses snapshots of another one.
FORMAT_VERSION = 3
#: The slot names of each stacked buffer field, in row order.
BUFFER_SLOTS = {"fbuf": FLOAT_SLOTS, "ibuf": INT_SLOTS, "bbuf": BOOL_SLOTS, "pbuf": PAIR_SLOTS}


class Row:
    """A named row of one of the stacked buffers of :class:`SimState` (its index is found from
    the attribute's name in :data:`BUFFER_SLOTS`).  Reading gives a view ``[B, M]`` (``[B, M, M]``
    for the pair buffer); assigning copies into the row, so the buffer stays the one memory."""

    def __init__(self, buffer: str):
        self.buffer = buffer

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name
        self.index = BUFFER_SLOTS[self.buffer].index(name)

    def __get__(self, obj: SimState | None, owner: type | None = None):
        if obj is None:
            return self
        return obj.__dict__[self.buffer][self.index]   # the hot path: no getattr

    def __set__(self, obj: SimState, value: np.ndarray) -> None:
        np.copyto(getattr(obj, self.buffer)[self.index], value)


@dataclass(eq=False)
class SimState:
    """The state of ``B`` airspaces of ``M`` slots (``[b, i]`` per slot; ``[b, i, j]`` per ordered
    pair, aircraft i with respect to j).  Empty slots hold :data:`~.layout.INT_INIT` and zeros.

    Attributes:
        fbuf: float ``[len(FLOAT_SLOTS), B, M]``: position, motion, commands, desired state and
            entry state (rows ``x_m`` ... ``entry_speed_mps`` below).
        ibuf: int64 ``[len(INT_SLOTS), B, M]``: identities and per-aircraft counters.
        bbuf: bool ``[len(BOOL_SLOTS), B, M]``: presence, conflict history and
            non-compliance.
        pbuf: bool ``[len(PAIR_SLOTS), B, M, M]``: pair state kept across steps.
        controllable: ``[B, M]`` present and not locked by the uncontrollable rule.
        any_c1: ``[B, M]`` some other aircraft within C1.
        freed: ``[B, M]`` slots emptied this step (not reused before the next one).
        in_c1, in_c2: ``[B, M, M]`` pairs inside C1 / C2 at the last update.
        pending_actions: int64 ``[d, B, M]``, ``d`` = ``WorldConfig.command_delay_steps``: the
            actions given but not yet carried out, oldest first (row ``r`` takes effect ``r + 1``
            steps from now; ``d = 0``: none, an empty array).  0 = no change: empty slots,
            newcomers and ignored actions.
        speed_cmd_mps: float ``[r, B, M]``, ``r`` = 1 when ``WorldConfig.response_accel_mps2``
            limits the acceleration, else 0 (an empty array): each aircraft's true-airspeed
            command (m/s), which ``speed_mps`` (the flown speed) approaches at that rate; a
            newcomer's is its entry speed.  Without the limit the speed jumps to its command,
            so ``speed_mps`` is the command and no row is kept.
        step_count: ``[B]`` decision steps flown in the current episode.
        n_spawned, n_exited, n_crashed: ``[B]`` aircraft that entered / exited / crashed.
        crash_events, los_events: ``[B]`` crashed pairs, losses of separation (C2 entries).
        los_pairs, predicted_pairs: ``[B]`` distinct pairs that lost separation / were
            predicted to.
        done: ``[B]`` bool, the episode is over (frozen until reset).
        wind_gust_mps: float ``[B, 2]``: each airspace's current wind gust (east, north; m/s),
            the random part of the world's wind (``WorldConfig.wind_gust_std_mps``; zeros
            without gusts), the gust of the next step flown.
        queue_remaining: ``[B]`` aircraft still queued; queue_next_time_s: ``[B]`` entry time of
            the next (+inf: none); spawn_step: ``[B]`` the step count at which it is due.
        queues: the traffic still to come, one :class:`~.traffic.SpawnQueue` per airspace.
        log: the finished aircraft (:class:`~.records.RecordLog`).
        pair_state: the pair module's neighbour list and nearest-C2 norm
            (:class:`~.pairs.PairState`; its caches are not state).
        rngs: one numpy generator per airspace (traffic draws and the uncontrollable rule).
    """

    fbuf: np.ndarray
    ibuf: np.ndarray
    bbuf: np.ndarray
    pbuf: np.ndarray
    controllable: np.ndarray
    any_c1: np.ndarray
    freed: np.ndarray
    in_c1: np.ndarray
    in_c2: np.ndarray
    pending_actions: np.ndarray
    speed_cmd_mps: np.ndarray
    step_count: np.ndarray
    n_spawned: np.ndarray
    n_exited: np.ndarray
    n_crashed: np.ndarray
    crash_events: np.ndarray
    los_events: np.ndarray
    los_pairs: np.ndarray
    predicted_pairs: np.ndarray
    done: np.ndarray
    wind_gust_mps: np.ndarray
    queue_remaining: np.ndarray
    queue_next_time_s: np.ndarray
    spawn_step: np.ndarray
    queues: list[SpawnQueue]
    log: RecordLog
    pair_state: PairState
    rngs: list[np.random.Generator]

    # rows of fbuf, [B, M] each
    x_m = Row("fbuf")
    y_m = Row("fbuf")
    z_m = Row("fbuf")
    heading_deg = Row("fbuf")
    speed_mps = Row("fbuf")
    alt_cmd_m = Row("fbuf")
    heading_cmd_deg = Row("fbuf")
    vz_mps = Row("fbuf")
    desired_alt_m = Row("fbuf")
    desired_heading_deg = Row("fbuf")
    desired_speed_mps = Row("fbuf")
    entry_time_s = Row("fbuf")
    entry_x_m = Row("fbuf")
    entry_y_m = Row("fbuf")
    entry_z_m = Row("fbuf")
    entry_heading_deg = Row("fbuf")
    entry_speed_mps = Row("fbuf")
    # rows of ibuf, int64 [B, M]
    agent_id = Row("ibuf")
    pair_id = Row("ibuf")
    entry_step = Row("ibuf")
    n_actions = Row("ibuf")
    n_conflicts = Row("ibuf")
    crash_with = Row("ibuf")
    last_action = Row("ibuf")
    # rows of bbuf, bool [B, M]
    present = Row("bbuf")
    ever_in_c2 = Row("bbuf")
    ever_in_partner_c2 = Row("bbuf")
    noncompliant = Row("bbuf")
    # rows of pbuf, bool [B, M, M]
    lock = Row("pbuf")
    los_ever = Row("pbuf")
    predicted_ever = Row("pbuf")

    @classmethod
    def empty(cls, b: int, m: int, rngs: list[np.random.Generator] | None = None,
              delay: int = 0, speed_rows: int = 0) -> SimState:
        """``b`` airspaces of ``m`` empty slots, nothing queued, every episode over (``done``),
        room for ``delay`` steps of pending actions and ``speed_rows`` (0 or 1) rows of speed
        commands; ``rngs`` default to fresh unseeded generators."""
        if rngs is None:
            rngs = [np.random.default_rng(np.random.SeedSequence()) for _ in range(b)]
        return cls(**dict(zip(_SLOT_FIELDS, _slot_arrays(b, m, delay, speed_rows), strict=True)),
                   **_episode_fields(b, m, rngs))

    @property
    def n_airspaces(self) -> int:
        """``B``."""
        return self.fbuf.shape[1]

    @property
    def n_slots(self) -> int:
        """``M``."""
        return self.fbuf.shape[2]

    @property
    def delay(self) -> int:
        """``d``: the rows of ``pending_actions`` (the command delay it was made for)."""
        return self.pending_actions.shape[0]

    @property
    def speed_rows(self) -> int:
        """``r``: the rows of ``speed_cmd_mps`` (1 under an acceleration limit, else 0)."""
        return self.speed_cmd_mps.shape[0]

    @property
    def positions_m(self) -> np.ndarray:
        """``[3, B, M]`` the stacked ``x_m, y_m, z_m`` (a view: the same memory)."""
        return self.fbuf[XYZ]

    @property
    def hdist_m(self) -> np.ndarray:
        """``[B, M, M]`` horizontal distance of each pair of present aircraft (+inf otherwise,
        and on the diagonal); computed on first access after an update, kept in ``pair_state``."""
        if self.pair_state.hdist_m is None:
            self._dense_geometry()
        return self.pair_state.hdist_m

    @property
    def dz_abs_m(self) -> np.ndarray:
        """``[B, M, M]`` absolute altitude difference of each slot pair (as :attr:`hdist_m`)."""
        if self.pair_state.dz_abs_m is None:
            self._dense_geometry()
        return self.pair_state.dz_abs_m

    def goal_diffs(self) -> np.ndarray:
        """``[3, B, M]`` desired − current of (altitude, heading wrapped to (−180, 180], speed),
        rows ``layout.D_ALT``, ``D_HDG``, ``D_SPD``."""
        d = self.fbuf[DESIRED] - self.fbuf[ACTUAL]
        wrap180_inplace(d[D_HDG])
        return d

    def _dense_geometry(self) -> None:
        ps = self.pair_state
        ps.hdist_m, ps.dz_abs_m = dense_geometry(self.x_m, self.y_m, self.z_m, self.present)

    def grown(self, m_new: int) -> SimState:
        """This state with every per-slot and per-pair array padded to ``m_new`` slots, the new
        ones empty (the other fields shared); the pair module's state is made anew but keeps
        the nearest-C2 norm of the old slots."""
        b, m_old = self.n_airspaces, self.n_slots
        padded = dict(zip(_SLOT_FIELDS, _slot_arrays(b, m_new, self.delay, self.speed_rows),
                          strict=True))
        for name, new in padded.items():
            old = getattr(self, name)
            new[(...,) + (slice(0, m_old),) * (old.ndim - 1 - (name in _STACKED))] = old
        pair_state = PairState.empty(b, m_new)
        pair_state.near[:, :m_old] = self.pair_state.near
        return dataclasses.replace(self, **padded, pair_state=pair_state)

    def clear(self, mask: np.ndarray) -> None:
        """Empty the airspaces of ``mask`` ``[B]``: slots, pair arrays and counters (their
        queues, records and generators are the caller's to renew)."""
        for name in _SLOT_FIELDS:
            arr = getattr(self, name)
            if name == "ibuf":
                arr[:, mask] = INT_INIT
            elif name in _STACKED:
                arr[:, mask] = 0
            else:
                arr[mask] = 0
        for name in _COUNTERS:
            getattr(self, name)[mask] = 0
        self.wind_gust_mps[mask] = 0.0
        self.pair_state.dirty |= mask

    def take(self, index: np.ndarray, rngs: list[np.random.Generator],
             out: SimState | None = None) -> SimState:
        """The airspaces ``index`` ``[K]`` (repeats allowed) as a new state of ``K`` airspaces
        with the generators ``rngs``: the slot and pair arrays, ``step_count``, ``n_spawned``
        and ``done`` copied, ``freed`` and every other counter zero, nothing queued, no records,
        a new pair state.  The pending actions are copied (a controller knows what it has
        commanded) but not the ``noncompliant`` flags: the copy, a controller's look-ahead
        (``BatchedAirspace.fork``), assumes that every aircraft complies, as the controller does
        not know who will not.  The speed commands (``speed_cmd_mps``) are copied too.
        ``out``: a state of the same shape made earlier, whose slot arrays are overwritten
        (saves their allocation).  The wind gust (``wind_gust_mps``) is
        copied: the copy's gusts go on from the source's, with its own generators."""
        k, m = len(index), self.n_slots
        if (out is None or out.n_airspaces != k or out.n_slots != m or out.delay != self.delay
                or out.speed_rows != self.speed_rows):
            out = SimState.empty(k, m, rngs, self.delay, self.speed_rows)
        else:
            for name, value in _episode_fields(k, m, rngs).items():
                setattr(out, name, value)
        for name in _SLOT_FIELDS:
            if name != "freed":
                np.take(getattr(self, name), index, axis=1 if name in _STACKED else 0,
                        out=getattr(out, name))
        out.freed[:] = False
        out.noncompliant[:] = False
        out.step_count, out.done = self.step_count[index], self.done[index]
        out.n_spawned = self.n_spawned[index]
        out.wind_gust_mps = self.wind_gust_mps[index]
        return out


#: The per-slot and per-pair array fields, in the order :func:`_slot_arrays` makes them.
_SLOT_FIELDS = ("fbuf", "ibuf", "bbuf", "pbuf", "controllable", "any_c1", "freed", "in_c1",
                "in_c2", "pending_actions", "speed_cmd_mps")
#: The fields of :data:`_SLOT_FIELDS` with a leading row axis before ``[B, ...]``.
_STACKED = frozenset(BUFFER_SLOTS) | {"pending_actions", "speed_cmd_mps"}
#: The ``[B]`` counters that a reset zeroes.
_COUNTERS = ("step_count", "n_spawned", "n_exited", "n_crashed", "crash_events", "los_events",
             "los_pairs", "predicted_pairs")


def _slot_arrays(b: int, m: int, delay: int = 0, speed_rows: int = 0) -> tuple[np.ndarray, ...]:
    """Empty arrays of :data:`_SLOT_FIELDS` for ``b`` airspaces of ``m`` slots (``delay`` rows
    of pending actions, ``speed_rows`` rows of speed commands)."""
    ibuf = np.empty((len(INT_SLOTS), b, m), np.int64)
    ibuf[:] = INT_INIT
    return (np.zeros((len(FLOAT_SLOTS), b, m)), ibuf, np.zeros((len(BOOL_SLOTS), b, m), bool),
            np.zeros((len(PAIR_SLOTS), b, m, m), bool), np.zeros((b, m), bool),
            np.zeros((b, m), bool), np.zeros((b, m), bool), np.zeros((b, m, m), bool),
            np.zeros((b, m, m), bool), np.zeros((delay, b, m), np.int64),
            np.zeros((speed_rows, b, m)))


def _episode_fields(b: int, m: int, rngs: list[np.random.Generator]) -> dict:
    """The fields other than :data:`_SLOT_FIELDS` of ``b`` airspaces before their first
    episode: counters zero, ``done``, nothing queued, no records, a new pair state."""
    out = {name: np.zeros(b, np.int64) for name in _COUNTERS}
    out.update(done=np.ones(b, bool), wind_gust_mps=np.zeros((b, 2)),
               queue_remaining=np.zeros(b, np.int64), queue_next_time_s=np.full(b, np.inf),
               spawn_step=np.full(b, np.iinfo(np.int64).max), queues=[empty_queue()] * b,
               log=RecordLog(b), pair_state=PairState.empty(b, m), rngs=list(rngs))
    return out


def state_names() -> frozenset[str]:
    """Every name a :class:`SimState` answers: its fields, its rows and its properties."""
    rows = {name for names in BUFFER_SLOTS.values() for name in names}
    props = {"n_airspaces", "n_slots", "delay", "speed_rows", "positions_m", "hdist_m", "dz_abs_m"}
    return frozenset({f.name for f in fields(SimState)} | rows | props)
