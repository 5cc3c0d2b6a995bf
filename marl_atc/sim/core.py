"""The batched airspace simulator: B independent airspaces × M aircraft slots.

Everything per aircraft or per pair is an array operation over ``[B, M]`` or ``[B, M, M]``; the
only Python loops run over *events* (spawns, new conflicts), never over aircraft or pairs.

Performance (``docs/performance.md``): pair quantities are evaluated on a neighbour list (the
pairs within C1 or crash reach plus a 20 km skin, maintained across steps) with the same per-pair
arithmetic as the dense formulas, the ``[B, M, M]`` boolean matrices are scattered from it, and
the dense ``hdist_m`` / ``dz_abs_m`` / ``nearest_c2_norm`` are computed on first access.  Results
are bit-for-bit those of the dense implementation (``benchmarks/golden.py``).

Slot life cycle: a spawned aircraft takes a free slot; when it exits, crashes or is truncated,
its slot is freed and may not be reused in the same step (``freed`` this step), so that a
leaving aircraft's last transition and a newcomer never share a slot within one step.

Order of one :meth:`BatchedAirspace.step`:
1. apply the actions of controllable aircraft to their commands (uncontrollable ones: ignored);
2. fly the step in closed form (:mod:`marl_atc.sim.dynamics`);
3. crashes: 3-D distance < 100 m at the closest approach of each 0.1 s interval (segment CPA),
   checked only for pairs close enough at the step's start to meet within it;
4. exits (horizontal distance > radius), truncation at the step limit;
5. free slots, spawn new aircraft (pairs) into other free slots;
6. pairwise geometry at the step's end: C1/C2, adjacency, new conflicts (uncontrollable rule);
7. rewards of the aircraft present at the step's start, with Φ(s') from step 6.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import SimConfig
from .dynamics import N_ACTIONS, StepMotion, fly_step, mod360_inplace, position_at, wrap180_inplace
from .kinematics import (
    cpa_time_and_distance,
    horizontal_velocity,
    pair_delta,
    pairwise_delta,
    segment_min_distance,
)
from .reward import RewardConstants, potential, predicted_threat, safety_cost, separation_potential
from .reward import compute as compute_reward
from .traffic import ENTRY_TOLERANCE_S, SPAWN_FIELDS, SpawnQueue, empty_queue, traffic_mode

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

# Per-slot state lives in a few stacked buffers; the public attributes (``x_m``, ``present``, …)
# are views of their rows.  Row order matters: ``[x, y, z]`` are gathered together for the pair
# geometry, ``[z, heading, speed]`` and the desired values are subtracted in one pass, rows
# ``speed, alt_cmd, heading_cmd`` take the action deltas in one pass, ``[z, heading]`` take
# ``[alt_cmd, heading_cmd]`` in one copy, and the dynamic state (``_DYN_SLOTS``, the first rows)
# is written back in one ``copyto`` per step.  The code reaches these row groups only through
# the named slices below, which check the order when the module is imported.
_DYN_SLOTS = ("x_m", "y_m", "z_m", "heading_deg", "speed_mps", "alt_cmd_m", "heading_cmd_deg",
              "vz_mps")
_FLOAT_SLOTS = _DYN_SLOTS + ("desired_alt_m", "desired_heading_deg", "desired_speed_mps",
                             "entry_time_s", "entry_x_m", "entry_y_m", "entry_z_m",
                             "entry_heading_deg", "entry_speed_mps")
_F = {name: k for k, name in enumerate(_FLOAT_SLOTS)}
_INT_SLOTS = ("agent_id", "pair_id", "entry_step", "n_actions", "n_conflicts", "crash_with")
_INT_START = {"agent_id": -1, "pair_id": -1, "entry_step": 0, "n_actions": 0, "n_conflicts": 0,
              "crash_with": -1}     # value of an empty slot
_INT_INIT = np.array([_INT_START[name] for name in _INT_SLOTS], np.int64)[:, None, None]
_I = {name: k for k, name in enumerate(_INT_SLOTS)}
_BOOL_SLOTS = ("present", "ever_in_c2", "ever_in_partner_c2")
_B = {name: k for k, name in enumerate(_BOOL_SLOTS)}


def _rows(index: dict[str, int], *names: str, limit: int | None = None) -> slice:
    """The buffer rows of ``names`` (``index``: a name → row map) as one slice, so that a
    one-pass operation on a row group is a view; raises at import time unless the rows are
    contiguous and in the order given (and, with ``limit``, all below it), so reordering a slot
    tuple cannot silently make the step read or write the wrong rows."""
    lo = index[names[0]]
    hi = lo + len(names)
    if [index[n] for n in names] != list(range(lo, hi)) or (limit is not None and hi > limit):
        within = f", within the first {limit}" if limit is not None else ""
        raise AssertionError(f"state rows {names} must be contiguous and in this order{within}")
    return slice(lo, hi)


# The next dynamic state (``BatchedAirspace._next``) has the rows of ``_DYN_SLOTS`` only: the
# slices marked "dyn" index it as well as the float buffer, so they must lie within ``_DYN``.
_NDYN = len(_DYN_SLOTS)
_DYN = _rows(_F, *_DYN_SLOTS)
if _DYN.start != 0:
    raise AssertionError("_FLOAT_SLOTS must start with _DYN_SLOTS")
_XY = _rows(_F, "x_m", "y_m", limit=_NDYN)                               # dyn
_XYZ = _rows(_F, "x_m", "y_m", "z_m", limit=_NDYN)                       # dyn
_Z_HDG = _rows(_F, "z_m", "heading_deg", limit=_NDYN)                    # dyn
#: rows that take the action deltas (``_Consts.action_delta``), in this order
_CMD_SLOTS = ("speed_mps", "alt_cmd_m", "heading_cmd_deg")
_CMD = _rows(_F, *_CMD_SLOTS, limit=_NDYN)                               # dyn
_CMD_Z_HDG = _rows(_F, "alt_cmd_m", "heading_cmd_deg", limit=_NDYN)      # dyn, as _Z_HDG
_ROW_Z, _ROW_HDG, _ROW_SPD = _F["z_m"], _F["heading_deg"], _F["speed_mps"]
_ROW_ALT_CMD, _ROW_HDG_CMD, _ROW_VZ = _F["alt_cmd_m"], _F["heading_cmd_deg"], _F["vz_mps"]
# The goal diff stack (``_diff_stack``): desired − current of (altitude, heading, speed), in
# this order; ``_D_ALT`` … index its rows.
_GOAL_SLOTS = (("desired_alt_m", "z_m"), ("desired_heading_deg", "heading_deg"),
               ("desired_speed_mps", "speed_mps"))
_DESIRED = _rows(_F, *(want for want, _ in _GOAL_SLOTS))
_ACTUAL = _rows(_F, *(have for _, have in _GOAL_SLOTS))
_D_ALT, _D_HDG, _D_SPD = (_F[have] - _ACTUAL.start for have in ("z_m", "heading_deg", "speed_mps"))
# Bool rows copied into the finished records.
_B_REC = _rows(_B, "ever_in_c2", "ever_in_partner_c2")
# Pair state kept from step to step (cleared for leavers); in_c1/in_c2 are recomputed each step.
_PAIR_SLOTS = ("lock", "los_ever", "predicted_ever")

# Float-buffer row of each spawn-table column written at entry (entry_time_s is the clock).
_SPAWN_ROWS = [(_F[dst], SPAWN_FIELDS.index(src)) for dst, src in (
    ("x_m", "x_m"), ("y_m", "y_m"), ("z_m", "z_m"), ("speed_mps", "speed_mps"),
    ("heading_deg", "heading_deg"), ("alt_cmd_m", "z_m"), ("heading_cmd_deg", "heading_deg"),
    ("desired_alt_m", "desired_alt_m"), ("desired_speed_mps", "desired_speed_mps"),
    ("desired_heading_deg", "desired_heading_deg"), ("entry_x_m", "x_m"),
    ("entry_y_m", "y_m"), ("entry_z_m", "z_m"), ("entry_heading_deg", "heading_deg"),
    ("entry_speed_mps", "speed_mps"))]
_SPAWN_DST = np.array([d for d, _ in _SPAWN_ROWS])
_SPAWN_SRC = np.array([s for _, s in _SPAWN_ROWS])

# Record fields gathered from the float / int / bool buffers.
_REC_FLOAT = [("entry_time_s", "entry_time_s"), ("entry_x_m", "entry_x_m"),
              ("entry_y_m", "entry_y_m"), ("entry_z_m", "entry_z_m"),
              ("entry_heading_deg", "entry_heading_deg"),
              ("entry_speed_mps", "entry_speed_mps"), ("desired_alt_m", "desired_alt_m"),
              ("desired_speed_mps", "desired_speed_mps"),
              ("desired_heading_deg", "desired_heading_deg"), ("x_m", "end_x_m"),
              ("y_m", "end_y_m"), ("z_m", "end_z_m"), ("heading_deg", "end_heading_deg"),
              ("speed_mps", "end_speed_mps")]
_REC_FLOAT_ROWS = np.array([_F[s] for s, _ in _REC_FLOAT])
_REC_INT = ("agent_id", "pair_id", "n_actions", "n_conflicts", "crash_with")
_REC_INT_ROWS = np.array([_I[s] for s in _REC_INT])

#: Extra horizontal margin of the neighbour list beyond the largest distance a step looks at
#: (C1 or the crash reach).  Aircraft move at most ``speed_max·dt`` per step, so a list stays
#: complete for ``(skin/2)/(speed_max·dt)`` steps (7 at 250 m/s); an airspace's list is also
#: rebuilt when aircraft spawn there or it is reset.
NEIGHBOUR_SKIN_M = 20_000.0

_OFFDIAG: dict[int, np.ndarray] = {}
_TRIU: dict[int, np.ndarray] = {}


def _offdiag(m: int) -> np.ndarray:
    t = _OFFDIAG.get(m)
    if t is None:
        t = _OFFDIAG[m] = ~np.eye(m, dtype=bool)
    return t


def _triu(m: int) -> np.ndarray:
    t = _TRIU.get(m)
    if t is None:
        t = _TRIU[m] = np.triu(np.ones((m, m), bool), k=1)
    return t


@dataclass
class _Neighbours:
    """Candidate pairs of present aircraft, in both orientations (flat indices): every pair
    whose horizontal distance was below ``radius_m`` when its airspace's list was built.  Pairs
    in C1, in C2 or within crash reach are always in it, so the per-step geometry runs on these
    few pairs instead of all ``M²`` slot pairs (with exactly the same arithmetic per pair)."""

    key: tuple
    max_steps: int
    row: np.ndarray     # b·M + i   (own aircraft)
    col: np.ndarray     # b·M + j   (the other)
    f: np.ndarray       # (b·M + i)·M + j
    upper: np.ndarray   # i < j: one entry per unordered pair
    hd: np.ndarray | None = None   # geometry of the last update, aligned with the entries
    dz: np.ndarray | None = None


class _Consts:
    """Per-config constants of the step as 0-d arrays (a NumPy call with a 0-d array operand
    skips converting a Python float, ≈ 0.3 µs on small arrays) or as full ``[k, B, M]`` arrays
    (no broadcasting).  Same values, hence the same results; rebuilt when the config changes
    (it may be edited in place between steps) or the slots grow."""

    def __init__(self, cfg: SimConfig, b: int, m: int, key: tuple):
        air, rew = cfg.airspace, cfg.reward
        self.key = key
        a = np.array
        self.zero, self.one, self.inf, self.c360 = a(0.0), a(1.0), a(np.inf), a(360.0)
        self.c1_r, self.c1_h = a(air.c1_radius_m), a(air.c1_half_height_m)
        self.c2_r, self.c2_h = a(air.c2_radius_m), a(air.c2_half_height_m)
        self.radius = a(air.radius_m)
        self.dt = air.decision_dt_s
        self.n_actions = a(N_ACTIONS, np.uint64)
        self.reach_h = 2.0 * air.speed_max_mps * air.decision_dt_s + air.crash_distance_m
        self.reach_v = 2.0 * air.speed_max_mps * np.sin(np.deg2rad(
            air.max_flight_path_angle_deg)) * air.decision_dt_s + air.crash_distance_m
        self.reach_h0, self.reach_v0 = a(self.reach_h), a(self.reach_v)
        self.list_radius = max(air.c1_radius_m, self.reach_h) + NEIGHBOUR_SKIN_M
        self.list_steps = max(0, int((0.5 * NEIGHBOUR_SKIN_M - 1.0)
                                     // (air.speed_max_mps * air.decision_dt_s)))

        def rows(values):
            out = np.empty((len(values), b, m))
            out[:] = np.array(values)[:, None, None]
            return out

        # per-action deltas of the rows _CMD_SLOTS (the products step·(±1 or 0) of
        # dynamics.apply_actions) and their clamps, per row name
        sign = {"speed_mps": [0, 0, 0, 1, -1, 0, 0], "alt_cmd_m": [0, 1, -1, 0, 0, 0, 0],
                "heading_cmd_deg": [0, 0, 0, 0, 0, -1, 1]}
        step = {"speed_mps": air.speed_step_mps, "alt_cmd_m": air.alt_step_m,
                "heading_cmd_deg": air.heading_step_deg}
        lo = {"speed_mps": air.speed_min_mps, "alt_cmd_m": air.alt_min_m,
              "heading_cmd_deg": -np.inf}
        hi = {"speed_mps": air.speed_max_mps, "alt_cmd_m": air.alt_max_m,
              "heading_cmd_deg": np.inf}
        sign = np.array([sign[n] for n in _CMD_SLOTS], float)
        step = np.array([step[n] for n in _CMD_SLOTS])
        self.action_delta = step[:, None] * sign
        self.cmd_lo = rows([lo[n] for n in _CMD_SLOTS])
        self.cmd_hi = rows([hi[n] for n in _CMD_SLOTS])
        # rows of the goal diff stack (_GOAL_SLOTS: altitude, heading, speed)
        tol = {"z_m": air.goal_alt_tol_m, "heading_deg": air.goal_heading_tol_deg,
               "speed_mps": air.goal_speed_tol_mps}
        grid = {"z_m": air.alt_step_m, "heading_deg": air.heading_step_deg,
                "speed_mps": air.speed_step_mps}
        self.goal_tol = rows([tol[have] for _, have in _GOAL_SLOTS])
        self.goal_step = rows([grid[have] for _, have in _GOAL_SLOTS])
        self.step_limit = cfg.step_limit
        self.rew = RewardConstants(rew)
        self.inf_bm = np.full(b * m, np.inf)


@dataclass
class StepResult:
    """What one step produced, per slot ``[B, M]`` unless noted.

    Per-slot entries refer to the aircraft that occupied the slot at the step's *start*
    (``was_present``), except ``spawned``, which marks slots that received a new aircraft.
    A slot is never both (a freed slot is not reused in the same step).
    """

    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    crashed: np.ndarray
    exited: np.ndarray
    was_present: np.ndarray
    was_controllable: np.ndarray
    spawned: np.ndarray
    episode_terminated: np.ndarray  # [B]: no aircraft left and none to come
    episode_truncated: np.ndarray   # [B]: step limit reached


class BatchedAirspace:
    """B airspaces of the paper's experiment, stepped together.

    Arrays are attributes named with units, shape ``[B, M]`` (per slot) or ``[B, M, M]`` (per
    ordered pair, ``[b, i, j]`` = aircraft i with respect to j).  ``M`` (``n_slots``) grows when
    traffic needs more slots and ``config.grow_slots`` is on.  The state arrays are updated in
    place by :meth:`step`; ``in_c1``, ``in_c2``, ``controllable``, ``any_c1``, ``phi`` and
    ``freed`` are fresh arrays after every step.  ``hdist_m``, ``dz_abs_m`` and
    ``nearest_c2_norm`` are computed on first access after a step (they describe the current
    state, as of the last step or reset).  ``traffic_mode`` is the
    :class:`~marl_atc.sim.traffic.TrafficMode` of ``config.traffic``, built once.
    """

    def __init__(self, config: SimConfig | None = None, n_airspaces: int = 1):
        self.config = config if config is not None else SimConfig()
        self.config.validate()
        if n_airspaces < 1:
            raise ValueError(f"n_airspaces must be >= 1, got {n_airspaces}")
        self.n_airspaces = n_airspaces
        self.n_slots = self.config.initial_slots
        self.rngs: list[np.random.Generator] = [np.random.default_rng(
            np.random.SeedSequence()) for _ in range(n_airspaces)]
        b = n_airspaces
        self.step_count = np.zeros(b, np.int64)
        self._nl_dirty = np.ones(b, bool)
        self._allocate(self.n_slots)
        self.n_spawned = np.zeros(b, np.int64)
        self.n_exited = np.zeros(b, np.int64)
        self.n_crashed = np.zeros(b, np.int64)
        self.crash_events = np.zeros(b, np.int64)
        self.los_events = np.zeros(b, np.int64)
        self.los_pairs = np.zeros(b, np.int64)
        self.predicted_pairs = np.zeros(b, np.int64)
        self.done = np.ones(b, bool)
        # Per-airspace summary of the queues, so a step finds due spawns without a Python loop.
        self.queue_remaining = np.zeros(b, np.int64)
        self.queue_next_time_s = np.full(b, np.inf)
        # first step count at which the next queued aircraft is due (Poisson / scenario)
        self._spawn_step = np.full(b, np.iinfo(np.int64).max)
        self._spawn_dt = self.config.airspace.decision_dt_s
        self._consts_cache: _Consts | None = None
        self.queues: list[SpawnQueue] = [empty_queue()] * b
        self._records: list[list[np.ndarray]] = [[] for _ in range(b)]
        # The traffic mode (capacity, queues, entry rule, step limit), one for this config: it
        # reads config.traffic's fields live, and a scenario is loaded (and checked) here once.
        self.traffic_mode = traffic_mode(self.config.traffic)
        self.traffic_mode.prepare(self.config.airspace)

    # ------------------------------------------------------------------ storage
    def _allocate(self, m: int) -> None:
        b = self.n_airspaces
        self._fbuf = np.zeros((len(_FLOAT_SLOTS), b, m))
        self._ibuf = np.empty((len(_INT_SLOTS), b, m), np.int64)
        self._ibuf[:] = _INT_INIT
        self._bbuf = np.zeros((len(_BOOL_SLOTS), b, m), bool)
        self._pbuf = np.zeros((len(_PAIR_SLOTS), b, m, m), bool)
        for buf, names in ((self._fbuf, _FLOAT_SLOTS), (self._ibuf, _INT_SLOTS),
                           (self._bbuf, _BOOL_SLOTS), (self._pbuf, _PAIR_SLOTS)):
            for k, name in enumerate(names):
                setattr(self, name, buf[k])
        self._next = np.empty((len(_DYN_SLOTS), b, m))   # the next dynamic state, per step
        self.phi = np.zeros((b, m))
        self.controllable = np.zeros((b, m), bool)
        self.any_c1 = np.zeros((b, m), bool)
        self.freed = np.zeros((b, m), bool)
        self.in_c1 = np.zeros((b, m, m), bool)
        self.in_c2 = np.zeros((b, m, m), bool)
        self._near = np.full((b, m), np.inf)
        self._any_c2 = False
        # hdist_m / dz_abs_m / nearest_c2_norm: computed on demand (see the properties).
        self._hd_cache = np.full((b, m, m), np.inf)
        self._dz_cache = np.full((b, m, m), np.inf)
        self._near_cache = np.full((b, m), np.inf)
        self._nl: _Neighbours | None = None
        self._nl_dirty = np.ones(b, bool)
        self._pp_cache = None     # present-pair indices of the CPA prediction, per presence
        self._cpa_cache = None    # dense CPA of the current state (see _cpa_dense)

    def _grow(self, m_new: int) -> None:
        """Pad every per-slot array to ``m_new`` slots (new slots empty)."""
        old = {name: getattr(self, name) for name in
               ("_fbuf", "_ibuf", "_bbuf", "_pbuf", "phi", "controllable", "any_c1", "freed",
                "in_c1", "in_c2", "_near")}
        m_old = self.n_slots
        self._allocate(m_new)
        for name, arr in old.items():
            target = getattr(self, name)
            if name == "_pbuf":
                target[..., :m_old, :m_old] = arr
            elif arr.ndim == 3 and name in ("in_c1", "in_c2"):
                target[:, :m_old, :m_old] = arr
            else:
                target[..., :m_old] = arr
        self.n_slots = m_new
        self._c = self._consts()

    # ------------------------------------------------------------------ reset
    def seed(self, seed: int | None = None, seeds: list[int] | None = None,
             mask: np.ndarray | None = None) -> None:
        """Give each airspace b its own generator: ``SeedSequence([seed, b])``, or
        ``SeedSequence([seeds[b], 0])`` (so ``seeds=[s]`` equals ``seed=s`` with B = 1)."""
        idx = np.flatnonzero(self._mask(mask))
        for b in idx:
            if seeds is not None:
                entropy = [int(seeds[b]), 0]
            elif seed is not None:
                entropy = [int(seed), int(b)]
            else:
                entropy = None
            self.rngs[b] = np.random.default_rng(np.random.SeedSequence(entropy))

    def _mask(self, mask: np.ndarray | None) -> np.ndarray:
        if mask is None:
            return np.ones(self.n_airspaces, bool)
        # A copy: callers commonly pass ``sim.done`` itself, which reset() modifies.
        mask = np.array(mask, dtype=bool, copy=True)
        if mask.shape != (self.n_airspaces,):
            raise ValueError(f"reset mask must have shape ({self.n_airspaces},), got {mask.shape}")
        return mask

    def reset(self, mask: np.ndarray | None = None, seed: int | None = None,
              seeds: list[int] | None = None) -> np.ndarray:
        """Start new episodes in the airspaces selected by ``mask`` (all if None).

        Seeds, when given, re-create those airspaces' generators first (see :meth:`seed`).
        Returns the ``spawned`` mask ``[B, M]`` of aircraft present after the reset.
        """
        mask = self._mask(mask)
        if seed is not None or seeds is not None:
            self.seed(seed=seed, seeds=seeds, mask=mask)
        self._c = self._consts()
        self._fbuf[:, mask] = 0.0
        self._ibuf[:, mask] = _INT_INIT
        self._bbuf[:, mask] = False
        self._pbuf[:, mask] = False
        for arr in (self.phi, self.controllable, self.any_c1, self.freed, self.in_c1,
                    self.in_c2):
            arr[mask] = 0
        for arr in (self.step_count, self.n_spawned, self.n_exited, self.n_crashed,
                    self.crash_events, self.los_events, self.los_pairs, self.predicted_pairs):
            arr[mask] = 0
        self._nl_dirty |= mask
        self.done[mask] = False
        air = self.config.airspace
        for b in np.flatnonzero(mask):
            self._records[b] = []
            self.queues[b] = self.traffic_mode.queue(self.rngs[b], air)
            self._sync_queue(b)
        spawned = self._spawn(mask)
        self._update_pairs(spawned)
        self.phi[:] = self._potential()
        return spawned if spawned is not None else np.zeros(self.present.shape, bool)

    # ------------------------------------------------------------------ spawning
    def _sync_queue(self, b: int) -> None:
        q = self.queues[b]
        self.queue_remaining[b] = q.remaining
        t_next = q.table[q.next_index, 0] if q.remaining else np.inf
        self.queue_next_time_s[b] = t_next
        # the smallest step count s with t_next <= s·dt + tol (the due test, same floats)
        dt = self.config.airspace.decision_dt_s
        if not np.isfinite(t_next):
            self._spawn_step[b] = np.iinfo(np.int64).max
            return
        tol = ENTRY_TOLERANCE_S
        s = max(0, int(np.ceil((t_next - tol) / dt)))
        while s * dt + tol < t_next:
            s += 1
        while s > 0 and (s - 1) * dt + tol >= t_next:
            s -= 1
        self._spawn_step[b] = s

    def _spawn(self, active: np.ndarray | None) -> np.ndarray | None:
        """Move due aircraft from the queues into free slots; returns the ``spawned`` mask, or
        None when nobody spawned.  The loop runs over the due airspaces only (events); the new
        aircraft are then written in one vectorised pass."""
        cfg = self.config
        dt = cfg.airspace.decision_dt_s
        mode = self.traffic_mode
        if mode.scheduled and self._spawn_dt != dt:
            self._spawn_dt = dt          # the step length was edited: recompute the due steps
            for b in range(self.n_airspaces):
                self._sync_queue(b)
        due = mode.due(self.present, self.queue_remaining, self._spawn_step, self.step_count)
        if active is not None:
            due &= active
        if not np.count_nonzero(due):
            return None
        placed_b, placed_slots, placed_rows, placed_ids = [], [], [], []
        for b in due.nonzero()[0]:
            q = self.queues[b]
            n_new = mode.n_entering(q, self.present[b], self.step_count[b] * dt)
            if n_new == 0:
                continue
            free = np.flatnonzero(~self.present[b] & ~self.freed[b])
            if free.size < n_new:
                if cfg.grow_slots:
                    need = n_new - free.size
                    self._grow(max(2 * self.n_slots, self.n_slots + need))
                    free = np.flatnonzero(~self.present[b] & ~self.freed[b])
                else:
                    # Fixed slots: whatever does not fit waits (training: pairs together).
                    n_new = mode.n_fitting(free.size)
                    if n_new == 0:
                        continue
            slots = free[:n_new]
            placed_b.append(np.full(n_new, b))
            placed_slots.append(slots)
            placed_rows.append(q.table[q.next_index:q.next_index + n_new])
            placed_ids.append(self.n_spawned[b] + np.arange(n_new))
            self.n_spawned[b] += n_new
            q.next_index += n_new
            self._sync_queue(b)
        if not placed_b:
            return None
        bs = np.concatenate(placed_b)
        slots = np.concatenate(placed_slots)
        self._place(bs, slots, np.concatenate(placed_rows), np.concatenate(placed_ids))
        spawned = np.zeros((self.n_airspaces, self.n_slots), bool)
        spawned[bs, slots] = True
        return spawned

    def _place(self, bs: np.ndarray, slots: np.ndarray, rows: np.ndarray,
               agent_ids: np.ndarray) -> None:
        """Write new aircraft (queue ``rows``) into slots ``(bs[k], slots[k])``."""
        f = bs * self.n_slots + slots
        fl = self._fbuf.reshape(len(_FLOAT_SLOTS), -1)
        fl[_SPAWN_DST[:, None], f] = rows[:, _SPAWN_SRC].T
        fl[_F["vz_mps"], f] = 0.0
        fl[_F["entry_time_s"], f] = self.step_count[bs] * self.config.airspace.decision_dt_s
        il = self._ibuf.reshape(len(_INT_SLOTS), -1)
        il[:, f] = _INT_INIT[:, 0]
        il[_I["pair_id"], f] = rows[:, SPAWN_FIELDS.index("pair")].astype(np.int64)
        il[_I["agent_id"], f] = agent_ids
        il[_I["entry_step"], f] = self.step_count[bs]
        bl = self._bbuf.reshape(len(_BOOL_SLOTS), -1)
        bl[:, f] = False
        bl[_B["present"], f] = True
        self.controllable.reshape(-1)[f] = True

    # ------------------------------------------------------------------ dense pair geometry
    # hdist_m / dz_abs_m / nearest_c2_norm are public but the step never needs them whole (it
    # works on the neighbour list): they are computed on first access, with the original dense
    # formula, from the state (which only step() and reset() change, both refreshing them).
    @property
    def hdist_m(self) -> np.ndarray:
        """``[B, M, M]`` horizontal distance of each pair of present aircraft (+inf otherwise,
        and on the diagonal)."""
        if self._hd_cache is None:
            self._dense_geometry()
        return self._hd_cache

    @hdist_m.setter
    def hdist_m(self, value: np.ndarray) -> None:
        self._hd_cache = value

    @property
    def dz_abs_m(self) -> np.ndarray:
        """``[B, M, M]`` absolute altitude difference of each slot pair."""
        if self._dz_cache is None:
            self._dense_geometry()
        return self._dz_cache

    @dz_abs_m.setter
    def dz_abs_m(self, value: np.ndarray) -> None:
        self._dz_cache = value

    @property
    def nearest_c2_norm(self) -> np.ndarray:
        """``[B, M]`` min over neighbours of max(d_h/R_C2, |dz|/H_C2) (≥ 1 when none is in
        C2, +inf without neighbours)."""
        if self._near_cache is None:
            air = self.config.airspace
            norm = np.maximum(self.hdist_m / air.c2_radius_m, self.dz_abs_m / air.c2_half_height_m)
            self._near_cache = norm.min(axis=2, initial=np.inf)
        return self._near_cache

    @nearest_c2_norm.setter
    def nearest_c2_norm(self, value: np.ndarray) -> None:
        self._near_cache = value

    def _dense_geometry(self) -> None:
        dx = pairwise_delta(self.x_m)
        dy = pairwise_delta(self.y_m)
        hd = np.sqrt(dx * dx + dy * dy)
        valid = self.present[:, :, None] & self.present[:, None, :]
        diag = np.arange(self.n_slots)
        valid[:, diag, diag] = False
        self._hd_cache = np.where(valid, hd, np.inf)
        self._dz_cache = np.abs(pairwise_delta(self.z_m))

    # ------------------------------------------------------------------ neighbour list
    def _neighbours(self, spawned: np.ndarray | None, gone_any: bool) -> _Neighbours:
        """The neighbour list, valid for the current positions: rebuilt in full every
        ``max_steps`` updates (or when slots or the config changed), rebuilt for the airspaces
        that reset, purged of leavers and extended by the pairs of newcomers."""
        c = self._c
        key = (self.n_slots, c.list_radius, c.list_steps)
        nl = self._nl
        if nl is None or nl.key != key or self._nl_age >= nl.max_steps:
            self._rebuild_neighbours(None, key)
            return self._nl
        self._nl_age += 1
        if gone_any:
            pf = self.present.reshape(-1)
            keep = pf[nl.row] & pf[nl.col]
            nl.row, nl.col, nl.f, nl.upper = nl.row[keep], nl.col[keep], nl.f[keep], \
                nl.upper[keep]
        if np.count_nonzero(self._nl_dirty):
            need = self._nl_dirty if spawned is None else self._nl_dirty | spawned.any(axis=1)
            self._rebuild_neighbours(need, key)
        elif spawned is not None:
            self._add_newcomers(spawned, key[1])
        return self._nl

    def _add_newcomers(self, spawned: np.ndarray, radius: float) -> None:
        """Append the pairs of newly spawned aircraft (their slots have no entries: leavers
        are purged when they leave, and a freed slot is not reused in the same step)."""
        nl = self._nl
        m = self.n_slots
        s = spawned.reshape(-1).nonzero()[0]          # b·M + i of each newcomer
        bs = s // m
        pos = self._fbuf[_XY].reshape(2, -1)
        others = self._fbuf[_XY, bs]                   # [2, S, M]: everybody in its airspace
        dx = others[0] - pos[0, s, None]
        dy = others[1] - pos[1, s, None]
        close = (dx * dx + dy * dy < radius * radius) & self.present[bs]
        close[np.arange(s.size), s - bs * m] = False
        k, j = close.nonzero()
        own = s[k]
        other = bs[k] * m + j
        # newcomer → other always; other → newcomer only if the other is no newcomer itself
        back = ~spawned.reshape(-1)[other]
        i = own - bs[k] * m
        nl.row = np.concatenate([nl.row, own, other[back]])
        nl.col = np.concatenate([nl.col, other, own[back]])
        nl.f = np.concatenate([nl.f, own * m + j, (other * m + i)[back]])
        nl.upper = np.concatenate([nl.upper, i < j, (j < i)[back]])

    def _rebuild_neighbours(self, need: np.ndarray | None, key: tuple) -> None:
        m = self.n_slots
        radius = key[1]
        old = self._nl
        if need is None or need.all():
            bs = None
            x, y, p = self.x_m, self.y_m, self.present
        else:
            bs = need.nonzero()[0]
            x, y, p = self.x_m[bs], self.y_m[bs], self.present[bs]
        dx = pairwise_delta(x)
        dy = pairwise_delta(y)
        close = (dx * dx + dy * dy < radius * radius) & (p[:, :, None] & p[:, None, :]) \
            & _offdiag(m)
        f = close.reshape(-1).nonzero()[0]
        i = (f // m) % m
        j = f % m
        if bs is None:
            row = f // m
            col = row - i + j
        else:
            bm = bs[f // (m * m)] * m
            row, col = bm + i, bm + j
            f = row * m + j
        upper = i < j
        if bs is not None:
            keep = ~need[old.row // m]
            row = np.concatenate([old.row[keep], row])
            col = np.concatenate([old.col[keep], col])
            f = np.concatenate([old.f[keep], f])
            upper = np.concatenate([old.upper[keep], upper])
            max_steps = old.max_steps
        else:
            self._nl_age = 0
            max_steps = key[2]
        self._nl = _Neighbours(key=key, max_steps=max_steps, row=row, col=col, f=f, upper=upper)
        self._nl_dirty = np.zeros(self.n_airspaces, bool)

    # ------------------------------------------------------------------ geometry
    def _update_pairs(self, spawned: np.ndarray | None, gone_any: bool = False) -> None:
        """Pairwise geometry at the current instant; new conflicts and the uncontrollable rule.

        Evaluated on the neighbour list; the ``[B, M, M]`` boolean matrices are scattered from
        it (a pair outside the list is not in C1, hence not in C2)."""
        air = self.config.airspace
        c = self._c
        b, m = self.n_airspaces, self.n_slots
        self._hd_cache = self._dz_cache = self._near_cache = self._cpa_cache = None
        nl = self._neighbours(spawned, gone_any)
        pos = self._fbuf[_XYZ].reshape(3, -1)
        d = pair_delta(pos, nl.row, nl.col)        # [x, y, z]_j − [x, y, z]_i
        sq = d[:2] * d[:2]                         # rows of the _XYZ stack: x, y | z
        hd = np.sqrt(sq[0] + sq[1])
        dz = np.abs(d[2])
        nl.hd, nl.dz = hd, dz
        c1 = hd < c.c1_r
        c1 &= dz < c.c1_h
        in_c1 = np.zeros((b, m, m), bool)
        any_c1 = np.zeros(b * m, bool)
        in_c1.reshape(-1)[nl.f[c1]] = True
        any_c1[nl.row[c1]] = True
        self.in_c1 = in_c1
        self.any_c1 = any_c1.reshape(b, m)
        # norm = max(d/R, |dz|/H) < 1  ⇔  d < R and |dz| < H  (exact for a correctly rounded /)
        c2 = hd < c.c2_r
        c2 &= dz < c.c2_h
        k2 = c2.nonzero()[0]
        in_c2 = np.zeros((b, m, m), bool)
        near = c.inf_bm.copy()
        if k2.size:
            f2 = nl.f[k2]
            np.minimum.at(near, nl.row[k2], np.maximum(hd[k2] / air.c2_radius_m,
                                                       dz[k2] / air.c2_half_height_m))
            new = k2[~self.in_c2.reshape(-1)[f2] & nl.upper[k2]]
            if new.size:
                self._new_conflicts(nl, new)
            in_c2.reshape(-1)[f2] = True
            self.los_ever.reshape(-1)[f2] = True
        # Internal nearest-C2 norm: exact where a neighbour is inside C2 (the only place the
        # reward reads it), +inf elsewhere.
        self._near = near.reshape(b, m)
        self._any_c2 = k2.size > 0
        if not air.uncontrollable_permanent:
            self.lock &= in_c2
            # every lock now sits on a C2 pair, i.e. on an entry of k2
            locked = nl.row[k2[self.lock.reshape(-1)[nl.f[k2]]]] if k2.size else ()
        else:
            locked = self.lock.reshape(-1).nonzero()[0] // m if np.count_nonzero(self.lock) \
                else ()
        self.in_c2 = in_c2
        if len(locked):
            lock_any = np.zeros(b * m, bool)
            lock_any[locked] = True
            self.controllable = self.present & ~lock_any.reshape(b, m)
        else:
            self.controllable = self.present.copy()
        if self.config.track_predicted_conflicts:
            self._predict_conflicts()

    def _new_conflicts(self, nl: _Neighbours, new: np.ndarray) -> None:
        """Count new C2 entries (``new``: list entries with i < j) and make one member of each
        new pair uncontrollable."""
        m = self.n_slots
        new = new[np.argsort(nl.f[new], kind="stable")]     # (b, i, j) order, as np.nonzero
        fi, fj = nl.row[new], nl.col[new]
        bs = fi // m
        is_, js = fi - bs * m, fj - bs * m
        n_conf = self.n_conflicts.reshape(-1)
        np.add.at(n_conf, fi, 1)
        np.add.at(n_conf, fj, 1)
        ever = self.ever_in_c2.reshape(-1)
        ever[fi] = True
        ever[fj] = True
        pid = self.pair_id.reshape(-1)
        same = pid[fi] == pid[fj]
        if same.any():
            partner = self.ever_in_partner_c2.reshape(-1)
            partner[fi[same]] = True
            partner[fj[same]] = True
        first = ~self.los_ever.reshape(-1)[nl.f[new]]
        np.add.at(self.los_pairs, bs[first], 1)
        np.add.at(self.los_events, bs, 1)
        # The seeded choice of who loses control comes from each airspace's own generator,
        # airspaces in order, pairs in (i, j) order.
        cuts = np.flatnonzero(bs[1:] != bs[:-1]) + 1
        for lo, hi in zip([0, *cuts], [*cuts, bs.size], strict=True):
            bb = int(bs[lo])
            pick_first = self.rngs[bb].random(hi - lo) < 0.5
            own = np.where(pick_first, is_[lo:hi], js[lo:hi])
            other = np.where(pick_first, js[lo:hi], is_[lo:hi])
            self.lock[bb, own, other] = True

    def _predict_conflicts(self) -> None:
        """State-based CPA (lookahead ``cpa_lookahead_s``) of every pair of present aircraft;
        counts new pairs whose predicted miss falls inside C2 (the IPR denominator)."""
        air = self.config.airspace
        b, m = self.n_airspaces, self.n_slots
        pairs = self._pp_cache
        p = self.present
        if pairs is None or pairs[0].shape != p.shape or not np.array_equal(pairs[0], p):
            f = (p[:, :, None] & p[:, None, :] & _triu(m)).reshape(-1).nonzero()[0]
            fi = f // m
            bs = f // (m * m)
            fj = bs * m + (f - fi * m)
            pairs = self._pp_cache = (p.copy(), f, fi, fj, bs, fj * m + fi % m)
        _, f, fi, fj, bs, fji = pairs
        if f.size == 0:
            return
        vel = np.empty((3,) + p.shape)
        horizontal_velocity(self.speed_mps, self.heading_deg, out=vel[:2])
        vel[2] = self.vz_mps
        vel = vel.reshape(3, -1)
        pos = self._fbuf[_XYZ].reshape(3, -1)
        # [P, 3] C-contiguous, as the dense original's last axis (einsum sums the same way)
        rel_p = np.ascontiguousarray(pair_delta(pos, fi, fj).T)
        rel_v = np.ascontiguousarray(pair_delta(vel, fi, fj).T)
        _, miss = cpa_time_and_distance(rel_p, rel_v, self.config.cpa_lookahead_s)
        pred = np.hypot(miss[:, 0], miss[:, 1]) < air.c2_radius_m
        pred &= np.abs(miss[:, 2]) < air.c2_half_height_m
        if not np.count_nonzero(pred):
            return
        ever = self.predicted_ever.reshape(-1)
        new = pred & ~ever[f]
        self.predicted_pairs += np.bincount(bs[new], minlength=b)
        ever[f[pred]] = True
        ever[fji[pred]] = True

    # ------------------------------------------------------------------ derived state
    def _diff_stack(self) -> np.ndarray:
        """``[3, B, M]`` desired − current of (altitude, heading wrapped to (−180, 180], speed)."""
        d = self._fbuf[_DESIRED] - self._fbuf[_ACTUAL]
        wrap180_inplace(d[_D_HDG])
        return d

    def diffs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(z_diff_m, s_diff_mps, h_diff_deg)`` = desired − current, each ``[B, M]``."""
        d = self._diff_stack()
        return d[_D_ALT], d[_D_SPD], d[_D_HDG]

    def _potential(self, abs_diff: np.ndarray | None = None) -> np.ndarray:
        """Φ of every slot, ``[B, M]``: ``reward.potential`` (with the predicted-separation term
        when it is on) of the goal distance ``reward.goal_distance_steps``, here computed on the
        stacked ``abs_diff`` = |diffs| ``[3, B, M]`` in one division pass (same operations).
        0 in empty slots, since ``controllable`` implies ``present``."""
        c = self._c
        if abs_diff is None:
            abs_diff = np.abs(self._diff_stack())
        q = abs_diff / c.goal_step
        steps = q[_D_ALT] + q[_D_SPD]       # |z|/100 + |s|/5 + |h|/5, in that order
        steps += q[_D_HDG]
        return potential(steps, self._near if self._any_c2 else None, self.any_c1,
                         self.controllable, c.rew,
                         self._separation_potential() if c.rew.separation else None)

    def _cpa_dense(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(t_cpa_s, miss_h_m, miss_z_m, valid)`` ``[B, M, M]`` of the current state:
        ``observation.cpa_blocks`` (lookahead ``cpa_lookahead_s``) and the present-pair mask;
        computed once per state (the predicted-separation potential and the predicted-intrusion
        cost share it)."""
        if self._cpa_cache is None:
            from .observation import cpa_blocks

            cfg = self.config
            p = self.present
            valid = p[:, :, None] & p[:, None, :] & ~np.eye(self.n_slots, dtype=bool)
            with np.errstate(invalid="ignore", divide="ignore"):   # empty slots: stale values
                t, miss_h, miss_z, _ = cpa_blocks(self, cfg.airspace, cfg.cpa_lookahead_s)
            self._cpa_cache = (t, miss_h, miss_z, valid)
        return self._cpa_cache

    def _separation_potential(self) -> np.ndarray:
        """``reward.separation_potential`` over the present pairs (dense ``[B, M, M]``; only
        computed when ``reward.predicted_conflict_potential > 0``)."""
        cfg = self.config
        t, miss_h, miss_z, valid = self._cpa_dense()
        with np.errstate(invalid="ignore", divide="ignore"):   # empty slots hold stale values
            return separation_potential(t, miss_h, miss_z, valid, cfg.airspace, cfg.reward)

    def _safety_cost(self, n_conf0: np.ndarray | None) -> np.ndarray:
        """``reward.safety_cost`` of every slot at the current state; ``n_conf0``: the
        ``n_conflicts`` at the step's start (None when ``los_penalty`` is off)."""
        cfg = self.config
        c = self._c
        if n_conf0 is None:
            new_los = c.zero
        else:
            if n_conf0.shape != self.n_conflicts.shape:    # slots grew: the new ones are empty
                n_conf0 = np.pad(n_conf0, ((0, 0), (0, self.n_slots - n_conf0.shape[1])))
            new_los = self.n_conflicts - n_conf0
        if c.rew.predicted_cost:
            t, miss_h, miss_z, valid = self._cpa_dense()
            with np.errstate(invalid="ignore", divide="ignore"):
                depth = predicted_threat(t, miss_h, miss_z, valid, cfg.airspace)
        else:
            depth = c.zero
        return safety_cost(new_los, self._near, depth, cfg.reward)

    def action_mask(self) -> np.ndarray:
        """``[B, M, 7]`` bool: all actions for controllable aircraft (and empty slots, so a
        masked categorical stays finite), only action 0 for uncontrollable ones."""
        mask = np.ones((self.n_airspaces, self.n_slots, N_ACTIONS), bool)
        mask[..., 1:] = ~(self.present & ~self.controllable)[..., None]
        return mask

    def _consts(self) -> _Consts:
        cfg = self.config
        t = cfg.traffic
        key = (tuple(cfg.airspace.__dict__.values()), tuple(cfg.reward.__dict__.values()),
               t.mode, t.step_limit, t.duration_s, self.n_slots)
        c = self._consts_cache
        if c is None or c.key != key:
            c = self._consts_cache = _Consts(cfg, self.n_airspaces, self.n_slots, key)
        return c

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray) -> StepResult:
        """Advance every running airspace by one decision step (the order of the module
        docstring).

        ``actions``: int ``[B, M]`` in 0–6; entries of empty slots and uncontrollable aircraft
        are ignored.  Airspaces whose episode is over (``done``) stay frozen until reset.
        """
        actions = self._integer_actions(actions)
        c = self._c = self._consts()
        n_conf0 = self.n_conflicts.copy() if c.rew.los_cost else None
        done_any = np.count_nonzero(self.done) > 0
        active = ~self.done
        # the aircraft this step flies (present in a running airspace), i.e. ``was_present``
        acting = self.present & active[:, None] if done_any else self.present.copy()
        was_controllable = acting & self.controllable
        live = np.where(was_controllable, actions, 0)
        if live.dtype != np.int64:
            live = live.astype(np.int64)
        # one unsigned comparison finds negative and too-large actions alike
        if np.count_nonzero(live.view(np.uint64) >= c.n_actions):
            raise ValueError(f"actions must lie in 0–{N_ACTIONS - 1}")
        was_present = acting
        self.n_actions += live.astype(bool)

        # 1–2. commands and the closed-form flight, into the next state
        motion, x1, y1, z1 = self._command_and_fly(live, acting)
        # 3. crashes along the step
        crashed = self._crashes(motion, acting, x1, y1, z1)
        any_crash = crashed is not None
        if not any_crash:
            crashed = np.zeros(acting.shape, bool)
        np.copyto(self._fbuf[_DYN], self._next, where=acting)
        if done_any:
            self.step_count += active
        else:
            self.step_count += 1

        # 4. exits and the step limit; leavers are recorded and leave their slots
        exited = np.hypot(self.x_m, self.y_m) > c.radius
        exited &= acting
        if any_crash:
            exited &= ~crashed
        limit = self.step_count >= c.step_limit
        if done_any:
            limit &= active
        limit_any = np.count_nonzero(limit) > 0
        abs_d = np.abs(self._diff_stack())
        ok = abs_d < c.goal_tol
        goal = ok[_D_ALT] & ok[_D_HDG]
        goal &= ok[_D_SPD]
        gone = crashed | exited if any_crash else exited
        gone_any = np.count_nonzero(gone) > 0
        if gone_any:
            self._remove(gone, crashed, exited, goal, any_crash)
        self.freed = gone

        # 5–6. newcomers, then the geometry of the new instant
        spawned = self._spawn(active & ~limit if done_any or limit_any else None)
        if spawned is None:
            spawned = np.zeros(acting.shape, bool)
            self._update_pairs(None, gone_any)
        else:
            if spawned.shape[1] != was_present.shape[1]:  # slots grew during spawning
                pad = ((0, 0), (0, spawned.shape[1] - was_present.shape[1]))
                was_present, was_controllable, crashed, exited, goal = (
                    np.pad(a, pad) for a in (was_present, was_controllable, crashed, exited,
                                             goal))
            self._update_pairs(spawned, gone_any)
            abs_d = np.abs(self._diff_stack())   # the newcomers' own; everybody else unchanged

        # 7. rewards of the aircraft present at the step's start, with Φ(s') from step 6
        reward = self._rewards(abs_d, goal, was_present, was_controllable,
                               crashed if any_crash else None, n_conf0, done_any)
        truncated, ep_term = self._end_episodes(active, limit, limit_any, was_present, crashed,
                                                exited, goal)
        return StepResult(reward, crashed | exited if any_crash else exited, truncated, crashed,
                          exited, was_present, was_controllable, spawned, ep_term, limit)

    def _integer_actions(self, actions: np.ndarray) -> np.ndarray:
        """``actions`` as an integer ``[B, M]`` array; raises ``ValueError`` on a wrong shape or
        non-integer values (the range is checked on the actions that apply)."""
        actions = np.asarray(actions)
        if actions.shape != (self.n_airspaces, self.n_slots):
            raise ValueError(f"actions must have shape {(self.n_airspaces, self.n_slots)}, got "
                             f"{actions.shape}")
        if actions.dtype.kind not in "iu":
            if not np.all(np.isfinite(actions)):
                raise ValueError("actions contain NaN or infinite values")
            if np.any(actions != np.round(actions)):
                raise ValueError("actions must be integers 0–6")
            actions = actions.astype(np.int64)
        return actions

    def _command_and_fly(self, live: np.ndarray, acting: np.ndarray
                         ) -> tuple[StepMotion, np.ndarray, np.ndarray, np.ndarray]:
        """Steps 1–2, written into the next dynamic state ``self._next``: the commands take the
        action deltas of ``live`` (``dynamics.apply_actions``, same numbers), then the step is
        flown in closed form (finished phases land exactly on their command).  Returns the
        step's motion and the end positions ``x1, y1, z1`` ``[B, M]``."""
        c = self._c
        nxt = self._next
        cmd = nxt[_CMD]                                 # speed, alt_cmd, heading_cmd
        np.add(self._fbuf[_CMD], c.action_delta[:, live], out=cmd)
        np.maximum(cmd, c.cmd_lo, out=cmd)
        np.minimum(cmd, c.cmd_hi, out=cmd)
        alt_cmd, hdg_cmd = nxt[_ROW_ALT_CMD], nxt[_ROW_HDG_CMD]
        mod360_inplace(hdg_cmd)                         # wrap_deg_360
        np.copyto(hdg_cmd, c.zero, where=hdg_cmd >= c.c360)
        motion, x1, y1, z1, h1, vz1 = fly_step(self.x_m, self.y_m, self.z_m, self.heading_deg,
                                               alt_cmd, nxt[_ROW_SPD], hdg_cmd,
                                               self.config.airspace, active=acting,
                                               xy_m=self._fbuf[_XY], out_xy=nxt[_XY])
        if z1 is alt_cmd and h1 is hdg_cmd:
            np.copyto(nxt[_Z_HDG], nxt[_CMD_Z_HDG])     # [z, heading] = [alt_cmd, heading_cmd]
        else:
            np.copyto(nxt[_ROW_Z], z1)
            np.copyto(nxt[_ROW_HDG], h1)
        np.copyto(nxt[_ROW_VZ], vz1)
        return motion, x1, y1, nxt[_ROW_Z]

    def _remove(self, gone: np.ndarray, crashed: np.ndarray, exited: np.ndarray,
                goal: np.ndarray, any_crash: bool) -> None:
        """Record the aircraft in ``gone`` ``[B, M]`` (exits and crashes) and clear their slots
        and pair state (the slots are freed; ``freed`` keeps them from reuse this step)."""
        self._record(gone, crashed, exited, goal)
        self.n_exited += exited.sum(axis=1)
        if any_crash:
            self.n_crashed += crashed.sum(axis=1)
        self.present &= ~gone
        gb, gm = np.nonzero(gone)
        self._pbuf[:, gb, gm, :] = False
        self._pbuf[:, gb, :, gm] = False
        self.in_c2[gb, gm, :] = False
        self.in_c2[gb, :, gm] = False
        self.agent_id[gb, gm] = -1

    def _rewards(self, abs_d: np.ndarray, goal: np.ndarray, was_present: np.ndarray,
                 was_controllable: np.ndarray, crashed: np.ndarray | None,
                 n_conf0: np.ndarray | None, done_any: bool) -> np.ndarray:
        """Step 7: ``reward.compute`` ``[B, M]`` of the aircraft present at the step's start,
        with Φ(s') of the new state (0 after an exit or a crash: the slot is no longer
        controllable) and Φ(s) from the last update, which it then replaces in ``phi``.
        ``crashed``: None when nobody crashed."""
        c = self._c
        phi_after = self._potential(abs_d)
        # Φ(s) is 0 in slots that were empty (phi is refreshed with Φ at every update)
        phi_before = np.where(was_present, self.phi, c.zero) if done_any else self.phi
        # the safety terms are paid by controllable and uncontrollable aircraft alike
        safety = self._safety_cost(n_conf0) if c.rew.safety else None
        reward = compute_reward(goal, self._near < c.one if self._any_c2 else None,
                                was_controllable, phi_before, phi_after, c.rew, crashed=crashed,
                                safety=safety, was_present=was_present)
        self.phi = phi_after
        return reward

    def _end_episodes(self, active: np.ndarray, limit: np.ndarray, limit_any: bool,
                      was_present: np.ndarray, crashed: np.ndarray, exited: np.ndarray,
                      goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Truncation at the step limit and episode ends; returns ``(truncated [B, M],
        episode_terminated [B])``.  Truncated aircraft stay present (their last state
        bootstraps); the airspace freezes (``done``)."""
        if limit_any:
            truncated = self.present & limit[:, None] & was_present
            if np.count_nonzero(truncated):
                self._record(truncated, crashed, exited, goal)
        else:
            truncated = np.zeros(was_present.shape, bool)
        drained = self.queue_remaining == 0
        if self.traffic_mode.ends_when_empty and np.count_nonzero(drained):
            ep_term = active & ~limit & drained & ~self.present.any(axis=1)
            self.done |= ep_term | limit
        else:
            ep_term = np.zeros(limit.shape, bool)
            if limit_any:
                self.done |= limit
        return truncated, ep_term

    def _crashes(self, motion: StepMotion, acting: np.ndarray, x1: np.ndarray, y1: np.ndarray,
                 z1: np.ndarray) -> np.ndarray | None:
        """Aircraft whose 3-D distance to another drops below ``crash_distance_m`` during the
        step, found by segment CPA on each tick interval; None when there are none.

        Only pairs close enough at the step's start to meet within it are candidates (taken
        from the neighbour list); of those, pairs whose start and end distances prove that the
        sampled track cannot come within ``crash_distance_m`` are skipped (a pair's relative
        position moves at most ``(v_i + v_j)`` m/s, so no point of the sampled polyline is
        closer than ``(|r0| + |r1| − (v_i + v_j)·dt)/2`` minus half a sample chord)."""
        air = self.config.airspace
        dt = air.decision_dt_s
        c = self._c
        reach_h, reach_v = c.reach_h, c.reach_v
        m = self.n_slots
        nl = self._nl
        if (nl is not None and nl.hd is not None and nl.key[0] == m
                and reach_h <= nl.key[1] - NEIGHBOUR_SKIN_M):
            near = nl.hd < c.reach_h0
            if not np.count_nonzero(near):
                return None
            near &= nl.dz < c.reach_v0
            near &= nl.upper
            e = near.nonzero()[0]
            e = e[np.argsort(nl.f[e], kind="stable")]    # (b, i, j) order, as np.nonzero
            fi, fj = nl.row[e], nl.col[e]
            r0 = np.sqrt(nl.hd[e] ** 2 + nl.dz[e] ** 2)
        else:  # no list yet, or a reconfigured reach: the dense original
            hd, dz = self.hdist_m, self.dz_abs_m
            bs, is_, js = np.nonzero((hd < reach_h) & (dz < reach_v))
            up = is_ < js
            bs, is_, js = bs[up], is_[up], js[up]
            fi, fj = bs * m + is_, bs * m + js
            r0 = np.sqrt(hd[bs, is_, js] ** 2 + dz[bs, is_, js] ** 2)
        af = acting.reshape(-1)
        keep = af[fi] & af[fj]
        n_sub = max(1, int(np.ceil(dt / air.tick_s - 1e-9)))
        if np.count_nonzero(keep):
            x1f, y1f, z1f = x1.reshape(-1), y1.reshape(-1), z1.reshape(-1)
            r1 = np.sqrt((x1f[fj] - x1f[fi]) ** 2 + (y1f[fj] - y1f[fi]) ** 2
                         + (z1f[fj] - z1f[fi]) ** 2)
            vf = motion.speed_mps.reshape(-1)
            travel = (vf[fi] + vf[fj]) * dt
            bound = 0.5 * (r0 + r1 - travel) - 0.5 * travel / n_sub - 1.0
            keep &= bound < air.crash_distance_m
        if not np.count_nonzero(keep):
            return None
        fi, fj = fi[keep], fj[keep]
        c = fi.size
        t = np.linspace(0.0, dt, n_sub + 1)
        both = np.concatenate([fi, fj])
        sub = StepMotion(**{k: getattr(motion, k).reshape(-1)[both][:, None]
                            for k in motion.__dataclass_fields__})
        x, y, z, _ = position_at(sub, t[None, :], air)
        track = np.stack([x, y, z], axis=-1)       # [2C, S+1, 3]
        rel = track[c:] - track[:c]
        d_min = segment_min_distance(rel[:, :-1], rel[:, 1:]).min(axis=1)
        hit = d_min < air.crash_distance_m
        if not np.count_nonzero(hit):
            return None
        crashed = np.zeros(acting.shape, bool)
        bs = fi[hit] // m
        is_, js = fi[hit] - bs * m, fj[hit] - bs * m
        crashed[bs, is_] = True
        crashed[bs, js] = True
        self.crash_with[bs, is_] = self.agent_id[bs, js]
        self.crash_with[bs, js] = self.agent_id[bs, is_]
        np.add.at(self.crash_events, bs, 1)
        return crashed

    # ------------------------------------------------------------------ records
    def _record(self, gone, crashed, exited, goal) -> None:
        """Note the final state of the aircraft in ``gone``; the structured records are only
        assembled when :meth:`finished_records` asks (a few gathers per step instead of a
        field-by-field copy)."""
        f = gone.reshape(-1).nonzero()[0]
        bs = f // gone.shape[1]
        chunk = (self._fbuf.reshape(len(_FLOAT_SLOTS), -1)[_REC_FLOAT_ROWS[:, None], f],
                 self._ibuf.reshape(len(_INT_SLOTS), -1)[_REC_INT_ROWS[:, None], f],
                 self._bbuf.reshape(len(_BOOL_SLOTS), -1)[_B_REC, f],
                 self.step_count[bs] * self.config.airspace.decision_dt_s,
                 crashed.reshape(-1)[f], exited.reshape(-1)[f], goal.reshape(-1)[f])
        # bs is sorted: one slice per airspace
        cuts = (bs[1:] != bs[:-1]).nonzero()[0] + 1
        for lo, hi in zip([0, *cuts], [*cuts, bs.size], strict=True):
            self._records[int(bs[lo])].append((chunk, lo, hi))

    def finished_records(self, b: int) -> np.ndarray:
        """Structured array (``RECORD_DTYPE``) of every aircraft that left airspace ``b`` in
        its current episode, by exit, crash or truncation, in the order they left."""
        parts = self._records[b]
        if not parts:
            return np.zeros(0, RECORD_DTYPE)
        cols = [np.concatenate([chunk[k][..., lo:hi] for chunk, lo, hi in parts], axis=-1)
                for k in range(7)]
        fl, il, bl, end_time, crash_f, exit_f, goal_f = cols
        rec = np.zeros(end_time.size, RECORD_DTYPE)
        for k, (_, dst) in enumerate(_REC_FLOAT):
            rec[dst] = fl[k]
        for k, name in enumerate(_REC_INT):
            rec[name] = il[k]
        for k, name in enumerate(_BOOL_SLOTS[_B_REC]):
            rec[name] = bl[k]
        rec["end_time_s"] = end_time
        rec["outcome"] = np.where(crash_f, OUTCOME_CRASH,
                                  np.where(exit_f, OUTCOME_EXIT, OUTCOME_TRUNCATED))
        rec["correct_exit"] = exit_f & goal_f
        return rec

    def adjacency(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A_all, A_C1, A_C2)``, each bool ``[B, M, M]`` over present aircraft, no self-loops.

        Fresh arrays: a caller may keep them across steps (the core updates its own pair state
        in place)."""
        p = self.present
        valid = (p[:, :, None] & p[:, None, :]) & _offdiag(self.n_slots)
        return valid, self.in_c1 & valid, self.in_c2.copy()
