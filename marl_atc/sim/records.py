"""Finished-aircraft records: their dtype, outcome codes, and the per-airspace log the core keeps.

Every aircraft that leaves an airspace (exit, crash, truncation) is noted when it leaves as a
few column gathers from the state buffers (:mod:`marl_atc.sim.layout`); the structured
``RECORD_DTYPE`` array is assembled only when :meth:`RecordLog.finished` (i.e.
:meth:`~marl_atc.sim.core.BatchedAirspace.finished_records`) asks.
"""

from __future__ import annotations

import numpy as np

from .layout import BOOL_ROW, BOOL_SLOTS, FLOAT_ROW, FLOAT_SLOTS, INT_ROW, INT_SLOTS, rows

#: Outcome codes in finished-aircraft records.
OUTCOME_EXIT, OUTCOME_CRASH, OUTCOME_TRUNCATED = 0, 1, 2

#: Fields of a finished-aircraft record (see :meth:`BatchedAirspace.finished_records`).
RECORD_DTYPE = np.dtype([
    ("agent_id", np.int64), ("pair_id", np.int64), ("entry_time_s", np.float64),
    ("end_time_s", np.float64), ("outcome", np.int8), ("correct_exit", np.bool_),
    ("entry_x_m", np.float64), ("entry_y_m", np.float64), ("entry_z_m", np.float64),
    ("entry_heading_deg", np.float64), ("entry_speed_mps", np.float64),
    ("desired_alt_m", np.float64), ("desired_speed_mps", np.float64),
    ("desired_heading_deg", np.float64), ("end_x_m", np.float64), ("end_y_m", np.float64),
    ("end_z_m", np.float64), ("end_heading_deg", np.float64), ("end_speed_mps", np.float64),
    ("n_actions", np.int64), ("n_conflicts", np.int64), ("ever_in_c2", np.bool_),
    ("ever_in_partner_c2", np.bool_), ("crash_with", np.int64),
])

# Record fields gathered from the float / int / bool buffers: (buffer row, record field).
REC_FLOAT = [("entry_time_s", "entry_time_s"), ("entry_x_m", "entry_x_m"),
             ("entry_y_m", "entry_y_m"), ("entry_z_m", "entry_z_m"),
             ("entry_heading_deg", "entry_heading_deg"),
             ("entry_speed_mps", "entry_speed_mps"), ("desired_alt_m", "desired_alt_m"),
             ("desired_speed_mps", "desired_speed_mps"),
             ("desired_heading_deg", "desired_heading_deg"), ("x_m", "end_x_m"),
             ("y_m", "end_y_m"), ("z_m", "end_z_m"), ("heading_deg", "end_heading_deg"),
             ("speed_mps", "end_speed_mps")]
REC_FLOAT_ROWS = np.array([FLOAT_ROW[s] for s, _ in REC_FLOAT])
REC_INT = ("agent_id", "pair_id", "n_actions", "n_conflicts", "crash_with")
REC_INT_ROWS = np.array([INT_ROW[s] for s in REC_INT])
#: Bool rows copied into the records (same field names).
B_REC = rows(BOOL_ROW, "ever_in_c2", "ever_in_partner_c2")


class RecordLog:
    """The finished aircraft of ``n_airspaces`` airspaces, per airspace in the order they left
    (cleared with :meth:`clear` when an airspace resets)."""

    def __init__(self, n_airspaces: int):
        # per airspace: (column blocks of one note, lo, hi) — that airspace's columns lo:hi;
        # the blocks of one note are shared by the airspaces it covers (a snapshot keeps that)
        self.parts: list[list[tuple[tuple[np.ndarray, ...], int, int]]] = [
            [] for _ in range(n_airspaces)]

    def clear(self, b: int) -> None:
        """Forget the records of airspace ``b`` (a new episode starts there)."""
        self.parts[b] = []

    def note(self, gone: np.ndarray, crashed: np.ndarray, exited: np.ndarray,
             goal: np.ndarray, fbuf: np.ndarray, ibuf: np.ndarray, bbuf: np.ndarray,
             step_count: np.ndarray, dt_s: float) -> None:
        """Note the final state of the aircraft in ``gone`` ``[B, M]`` (``crashed``,
        ``exited``, ``goal``: ``[B, M]`` outcome flags; ``fbuf``/``ibuf``/``bbuf``: the state
        buffers ``[rows, B, M]`` of :mod:`~marl_atc.sim.layout`; end time ``step_count [B] ·
        dt_s``): a few gathers per call instead of a field-by-field copy."""
        f = gone.reshape(-1).nonzero()[0]
        bs = f // gone.shape[1]
        chunk = (fbuf.reshape(len(FLOAT_SLOTS), -1)[REC_FLOAT_ROWS[:, None], f],
                 ibuf.reshape(len(INT_SLOTS), -1)[REC_INT_ROWS[:, None], f],
                 bbuf.reshape(len(BOOL_SLOTS), -1)[B_REC, f],
                 step_count[bs] * dt_s,
                 crashed.reshape(-1)[f], exited.reshape(-1)[f], goal.reshape(-1)[f])
        # bs is sorted: one slice per airspace
        cuts = (bs[1:] != bs[:-1]).nonzero()[0] + 1
        for lo, hi in zip([0, *cuts], [*cuts, bs.size], strict=True):
            self.parts[int(bs[lo])].append((chunk, lo, hi))

    def finished(self, b: int) -> np.ndarray:
        """Structured array (``RECORD_DTYPE``) of every aircraft noted for airspace ``b`` since
        its last :meth:`clear`, in the order they left."""
        parts = self.parts[b]
        if not parts:
            return np.zeros(0, RECORD_DTYPE)
        cols = [np.concatenate([chunk[k][..., lo:hi] for chunk, lo, hi in parts], axis=-1)
                for k in range(7)]
        fl, il, bl, end_time, crash_f, exit_f, goal_f = cols
        rec = np.zeros(end_time.size, RECORD_DTYPE)
        for k, (_, dst) in enumerate(REC_FLOAT):
            rec[dst] = fl[k]
        for k, name in enumerate(REC_INT):
            rec[name] = il[k]
        for k, name in enumerate(BOOL_SLOTS[B_REC]):
            rec[name] = bl[k]
        rec["end_time_s"] = end_time
        rec["outcome"] = np.where(crash_f, OUTCOME_CRASH,
                                  np.where(exit_f, OUTCOME_EXIT, OUTCOME_TRUNCATED))
        rec["correct_exit"] = exit_f & goal_f
        return rec
