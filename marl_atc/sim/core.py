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

This module holds :class:`BatchedAirspace` (allocation and growth of the state, seeding, reset,
spawning, the step and its sub-steps, the reward call, adjacency); its parts live beside it:
:mod:`~marl_atc.sim.layout` (which buffer row holds what), :mod:`~marl_atc.sim.constants` (the
step's per-config constants), :mod:`~marl_atc.sim.crashes` (step 3),
:mod:`~marl_atc.sim.pairs` (step 6: neighbour list, pair geometry, new conflicts, the CPA of
the present pairs) and :mod:`~marl_atc.sim.records` (finished-aircraft records,
``RECORD_DTYPE``).  The parts import nothing of this module: they take the airspace as the
structural :class:`~marl_atc.sim.state.AirspaceState`, and what they keep between steps
(:class:`~marl_atc.sim.pairs.PairState`, held here as ``pair_state``) and the step's constants
as named arguments; :func:`~marl_atc.sim.crashes.crashes` returns the crashed pairs, which
:meth:`BatchedAirspace._note_crashes` writes into ``crash_with`` and ``crash_events``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import SimConfig
from .constants import NEIGHBOUR_SKIN_M, StepConstants, step_constants
from .crashes import Crashes, crashes
from .dynamics import N_ACTIONS, StepMotion, fly_step, mod360_inplace, wrap180_inplace
from .external import ExternalFlight
from .kinematics import dense_geometry
from .layout import (
    ACTUAL,
    BOOL_ROW,
    BOOL_SLOTS,
    CMD,
    CMD_Z_HDG,
    D_ALT,
    D_HDG,
    D_SPD,
    DESIRED,
    DYN,
    DYN_SLOTS,
    FLOAT_ROW,
    FLOAT_SLOTS,
    INT_INIT,
    INT_ROW,
    INT_SLOTS,
    PAIR_SLOTS,
    ROW_ALT_CMD,
    ROW_HDG,
    ROW_HDG_CMD,
    ROW_SPD,
    ROW_VZ,
    ROW_Z,
    SPAWN_DST,
    SPAWN_SRC,
    XY,
    XYZ,
    Z_HDG,
)
from .pairs import (
    PairState,
    PresentCPA,
    cpa_present,
    offdiag,
    present_pair_term,
    update_pairs,
)
from .records import OUTCOME_CRASH, OUTCOME_EXIT, OUTCOME_TRUNCATED, RECORD_DTYPE, RecordLog
from .reward import compute as compute_reward
from .reward import potential, predicted_threat, safety_cost, separation_potential
from .traffic import ENTRY_TOLERANCE_S, SPAWN_FIELDS, SpawnQueue, empty_queue, traffic_mode

__all__ = ["NEIGHBOUR_SKIN_M", "OUTCOME_CRASH", "OUTCOME_EXIT", "OUTCOME_TRUNCATED",
           "RECORD_DTYPE", "BatchedAirspace", "StepResult"]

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
        self._consts_cache: StepConstants | None = None
        self.queues: list[SpawnQueue] = [empty_queue()] * b
        self._log = RecordLog(b)        # the finished aircraft, per airspace
        # The traffic mode (capacity, queues, entry rule, step limit), one for this config: it
        # reads config.traffic's fields live, and a scenario is loaded (and checked) here once.
        self.traffic_mode = traffic_mode(self.config.traffic)
        self.traffic_mode.prepare(self.config.airspace)

    # ------------------------------------------------------------------ storage
    def _allocate(self, m: int) -> None:
        """(Re)create every per-slot and per-pair array for ``m`` slots, empty (the stacked
        buffers of :mod:`~marl_atc.sim.layout` and their public row views)."""
        b = self.n_airspaces
        self._fbuf = np.zeros((len(FLOAT_SLOTS), b, m))
        self._ibuf = np.empty((len(INT_SLOTS), b, m), np.int64)
        self._ibuf[:] = INT_INIT
        self._bbuf = np.zeros((len(BOOL_SLOTS), b, m), bool)
        self._pbuf = np.zeros((len(PAIR_SLOTS), b, m, m), bool)
        self._bind_row_views()
        self._next = np.empty((len(DYN_SLOTS), b, m))   # the next dynamic state, per step
        self.phi = np.zeros((b, m))
        self.controllable = np.zeros((b, m), bool)
        self.any_c1 = np.zeros((b, m), bool)
        self.freed = np.zeros((b, m), bool)
        self.in_c1 = np.zeros((b, m, m), bool)
        self.in_c2 = np.zeros((b, m, m), bool)
        # what the pair module keeps between steps: neighbour list, nearest-C2 norm, the dense
        # views (hdist_m / dz_abs_m / nearest_c2_norm, computed on demand) and the CPA cache
        self.pair_state = PairState.empty(b, m)

    def _row_views(self):
        """``(buffer, names)`` of the stacked buffers whose rows are public attributes."""
        return ((self._fbuf, FLOAT_SLOTS), (self._ibuf, INT_SLOTS), (self._bbuf, BOOL_SLOTS),
                (self._pbuf, PAIR_SLOTS))

    def _bind_row_views(self) -> None:
        """Point each public per-slot attribute (``x_m``, ``present``, ...) at its buffer row."""
        for buf, names in self._row_views():
            for k, name in enumerate(names):
                setattr(self, name, buf[k])

    def __getstate__(self) -> dict:
        # Pickle and deepcopy copy each array on its own, so the row views would come back as
        # independent arrays that the buffer writes no longer reach (a copied env then resets
        # to an empty sector: SuperSuit's concat_vec_envs_v1 cloudpickles the env it is given).
        # The rows are left out here and re-bound to the copied buffers in __setstate__.
        state = self.__dict__.copy()
        for _, names in self._row_views():
            for name in names:
                state.pop(name, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_row_views()

    def _grow(self, m_new: int) -> None:
        """Pad every per-slot array to ``m_new`` slots (new slots empty)."""
        old = {name: getattr(self, name) for name in
               ("_fbuf", "_ibuf", "_bbuf", "_pbuf", "phi", "controllable", "any_c1", "freed",
                "in_c1", "in_c2")}
        old["near"] = self.pair_state.near
        m_old = self.n_slots
        self._allocate(m_new)
        for name, arr in old.items():
            target = self.pair_state.near if name == "near" else getattr(self, name)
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
        self._ibuf[:, mask] = INT_INIT
        self._bbuf[:, mask] = False
        self._pbuf[:, mask] = False
        for arr in (self.phi, self.controllable, self.any_c1, self.freed, self.in_c1,
                    self.in_c2):
            arr[mask] = 0
        for arr in (self.step_count, self.n_spawned, self.n_exited, self.n_crashed,
                    self.crash_events, self.los_events, self.los_pairs, self.predicted_pairs):
            arr[mask] = 0
        self.pair_state.dirty |= mask
        self.done[mask] = False
        air = self.config.airspace
        for b in np.flatnonzero(mask):
            self._log.clear(b)
            self.queues[b] = self.traffic_mode.airspace_queue(self.rngs[b], air, int(b),
                                                              self.n_airspaces)
            self._sync_queue(b)
        spawned = self._spawn(mask)
        update_pairs(self, self.pair_state, self._c, spawned)
        self.phi[:] = self._potential()
        return spawned if spawned is not None else np.zeros(self.present.shape, bool)

    # ------------------------------------------------------------------ fork
    def fork(self, index: np.ndarray, seed: int = 0, config: SimConfig | None = None,
             out: BatchedAirspace | None = None, entropy: np.ndarray | None = None
             ) -> BatchedAirspace:
        """The airspaces ``index`` ``[K]`` (repeats allowed) as a new simulator of K airspaces,
        for looking ahead: the same aircraft in the same slots and state (commands, locks,
        conflict flags, step count), and *no traffic still to come* — a controller knows the
        aircraft present now, not the ones that will enter.

        Counters (``los_events``, ``crash_events``, ``n_exited`` ...) and the finished records
        start from zero, so after stepping the fork they count what happened in it.  Airspace k
        gets the generator ``SeedSequence([seed, k])`` (the uncontrollable rule's draws), never
        the source's, or ``SeedSequence(entropy[k])`` when ``entropy`` (int ``[K, E]``) is given
        (so that a caller can make each fork airspace's draws independent of the batch).
        ``config``: the fork's config (default: this one; its airspace must be this one's, e.g.
        a copy with ``track_predicted_conflicts`` off).  ``out``: a fork of K
        airspaces made earlier, reused (its arrays are overwritten) to save the allocation.
        This simulator is not changed.
        """
        index = np.asarray(index, np.int64).reshape(-1)
        k, m = index.size, self.n_slots
        cfg = config if config is not None else self.config
        if cfg.airspace != self.config.airspace:
            raise ValueError("a fork must fly the same airspace as its source")
        if out is None or out.n_airspaces != k or out.config is not cfg:
            out = BatchedAirspace(cfg, k)
        if out.n_slots != m:
            out._allocate(m)
            out.n_slots = m
        for dst, src in zip((out._fbuf, out._ibuf, out._bbuf, out._pbuf),
                            (self._fbuf, self._ibuf, self._bbuf, self._pbuf), strict=True):
            np.take(src, index, axis=1, out=dst)
        out.in_c1, out.in_c2 = self.in_c1[index], self.in_c2[index]
        out.any_c1, out.controllable = self.any_c1[index], self.controllable[index]
        out.phi, out.freed = self.phi[index], np.zeros((k, m), bool)
        out.step_count, out.done = self.step_count[index], self.done[index]
        out.n_spawned = self.n_spawned[index]
        zero = np.zeros(k, np.int64)
        out.n_exited, out.n_crashed, out.crash_events = zero.copy(), zero.copy(), zero.copy()
        out.los_events, out.los_pairs, out.predicted_pairs = zero.copy(), zero.copy(), zero.copy()
        out.queue_remaining = zero
        out.queue_next_time_s = np.full(k, np.inf)
        out._spawn_step = np.full(k, np.iinfo(np.int64).max)
        out.queues = [empty_queue()] * k
        out._log = RecordLog(k)
        if entropy is None:
            out.seed(seed)
        else:
            out.rngs = [np.random.default_rng(np.random.SeedSequence([int(v) for v in row]))
                        for row in np.asarray(entropy, np.int64).reshape(k, -1)]
        out.pair_state = PairState.empty(k, m)
        out._c = out._consts()
        # the neighbour list of the copied positions; the copied C2 flags make nothing "new"
        update_pairs(out, out.pair_state, out._c, None)
        return out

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
        fl = self._fbuf.reshape(len(FLOAT_SLOTS), -1)
        fl[SPAWN_DST[:, None], f] = rows[:, SPAWN_SRC].T
        fl[FLOAT_ROW["vz_mps"], f] = 0.0
        fl[FLOAT_ROW["entry_time_s"], f] = self.step_count[bs] * self.config.airspace.decision_dt_s
        il = self._ibuf.reshape(len(INT_SLOTS), -1)
        il[:, f] = INT_INIT[:, 0]
        il[INT_ROW["pair_id"], f] = rows[:, SPAWN_FIELDS.index("pair")].astype(np.int64)
        il[INT_ROW["agent_id"], f] = agent_ids
        il[INT_ROW["entry_step"], f] = self.step_count[bs]
        bl = self._bbuf.reshape(len(BOOL_SLOTS), -1)
        bl[:, f] = False
        bl[BOOL_ROW["present"], f] = True
        self.controllable.reshape(-1)[f] = True

    # ------------------------------------------------------------------ dense pair geometry
    # hdist_m / dz_abs_m / nearest_c2_norm are public but the step never needs them whole (it
    # works on the neighbour list): they are computed on first access, with the original dense
    # formula, from the state (which only step() and reset() change, both refreshing them).
    # They are kept in ``pair_state``; setting one (None: recompute) sets it there.
    @property
    def positions_m(self) -> np.ndarray:
        """``[3, B, M]`` the stacked positions ``x_m, y_m, z_m`` (a view: the same memory)."""
        return self._fbuf[XYZ]

    @property
    def hdist_m(self) -> np.ndarray:
        """``[B, M, M]`` horizontal distance of each pair of present aircraft (+inf otherwise,
        and on the diagonal)."""
        if self.pair_state.hdist_m is None:
            self._dense_geometry()
        return self.pair_state.hdist_m

    @hdist_m.setter
    def hdist_m(self, value: np.ndarray) -> None:
        self.pair_state.hdist_m = value

    @property
    def dz_abs_m(self) -> np.ndarray:
        """``[B, M, M]`` absolute altitude difference of each slot pair."""
        if self.pair_state.dz_abs_m is None:
            self._dense_geometry()
        return self.pair_state.dz_abs_m

    @dz_abs_m.setter
    def dz_abs_m(self, value: np.ndarray) -> None:
        self.pair_state.dz_abs_m = value

    @property
    def nearest_c2_norm(self) -> np.ndarray:
        """``[B, M]`` min over neighbours of max(d_h/R_C2, |dz|/H_C2) (≥ 1 when none is in
        C2, +inf without neighbours)."""
        if self.pair_state.nearest_c2_norm is None:
            air = self.config.airspace
            norm = np.maximum(self.hdist_m / air.c2_radius_m, self.dz_abs_m / air.c2_half_height_m)
            self.pair_state.nearest_c2_norm = norm.min(axis=2, initial=np.inf)
        return self.pair_state.nearest_c2_norm

    @nearest_c2_norm.setter
    def nearest_c2_norm(self, value: np.ndarray) -> None:
        self.pair_state.nearest_c2_norm = value

    def _dense_geometry(self) -> None:
        ps = self.pair_state
        ps.hdist_m, ps.dz_abs_m = dense_geometry(self.x_m, self.y_m, self.z_m, self.present)

    # ------------------------------------------------------------------ derived state
    def _diff_stack(self) -> np.ndarray:
        """``[3, B, M]`` desired − current of (altitude, heading wrapped to (−180, 180], speed)."""
        d = self._fbuf[DESIRED] - self._fbuf[ACTUAL]
        wrap180_inplace(d[D_HDG])
        return d

    def diffs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(z_diff_m, s_diff_mps, h_diff_deg)`` = desired − current, each ``[B, M]``."""
        d = self._diff_stack()
        return d[D_ALT], d[D_SPD], d[D_HDG]

    def _potential(self, abs_diff: np.ndarray | None = None) -> np.ndarray:
        """Φ of every slot, ``[B, M]``: ``reward.potential`` (with the predicted-separation term
        when it is on) of the goal distance ``reward.goal_distance_steps``, here computed on the
        stacked ``abs_diff`` = |diffs| ``[3, B, M]`` in one division pass (same operations).
        0 in empty slots, since ``controllable`` implies ``present``."""
        c = self._c
        if abs_diff is None:
            abs_diff = np.abs(self._diff_stack())
        q = abs_diff / c.goal_step
        steps = q[D_ALT] + q[D_SPD]       # |z|/100 + |s|/5 + |h|/5, in that order
        steps += q[D_HDG]
        ps = self.pair_state
        return potential(steps, ps.near if ps.any_c2 else None, self.any_c1,
                         self.controllable, c.rew,
                         self._separation_potential() if c.rew.separation else None)

    def present_cpa(self, lookahead_s: float | None = None) -> list[PresentCPA]:
        """The straight-line CPA of every pair of present aircraft at the current state,
        per group of airspaces (``pairs.cpa_present``: ``[B_g, P, P]`` blocks), within
        ``lookahead_s`` (default ``config.cpa_lookahead_s``); computed once per state and
        lookahead, so that the reward's predicted terms and the observation's CPA features
        share it."""
        return cpa_present(self, self.pair_state, lookahead_s)

    def _separation_potential(self) -> np.ndarray:
        """``reward.separation_potential`` ``[B, M]`` over the present pairs (computed on the
        present aircraft, ``pairs.cpa_present``, and scattered back: its value in an empty
        slot, never read since Φ is 0 there, is 0; only computed when
        ``reward.predicted_conflict_potential > 0``)."""
        cfg = self.config
        def term(t, miss_h, miss_z, valid):
            return separation_potential(t, miss_h, miss_z, valid, cfg.airspace, cfg.reward)

        return present_pair_term(self, self.pair_state, term)

    def _safety_cost(self, n_conf0: np.ndarray | None, maneuvered: np.ndarray | float,
                     bad_exit: np.ndarray | float) -> np.ndarray:
        """``reward.safety_cost`` of every slot at the current state; ``n_conf0``: the
        ``n_conflicts`` at the step's start (None when ``los_penalty`` is off); ``maneuvered``,
        ``bad_exit``: the step's efficiency flags ``[B, M]`` (0 when their term is off)."""
        cfg = self.config
        c = self._c
        if n_conf0 is None:
            new_los = c.zero
        else:
            if n_conf0.shape != self.n_conflicts.shape:    # slots grew: the new ones are empty
                n_conf0 = np.pad(n_conf0, ((0, 0), (0, self.n_slots - n_conf0.shape[1])))
            new_los = self.n_conflicts - n_conf0
        if c.rew.predicted_cost:
            # on the present aircraft, scattered back (an empty slot has no pair: depth 0)
            def term(t, miss_h, miss_z, valid):
                return predicted_threat(t, miss_h, miss_z, valid, cfg.airspace)

            depth = present_pair_term(self, self.pair_state, term)
        else:
            depth = c.zero
        return safety_cost(new_los, self.pair_state.near, depth, cfg.reward, maneuvered, bad_exit)

    def action_mask(self) -> np.ndarray:
        """``[B, M, 7]`` bool: all actions for controllable aircraft (and empty slots, so a
        masked categorical stays finite), only action 0 for uncontrollable ones."""
        mask = np.ones((self.n_airspaces, self.n_slots, N_ACTIONS), bool)
        mask[..., 1:] = ~(self.present & ~self.controllable)[..., None]
        return mask

    def _consts(self) -> StepConstants:
        """The step constants of the current config and slot count (rebuilt when they change)."""
        c = self._consts_cache = step_constants(self.config, self.n_airspaces, self.n_slots,
                                                self._consts_cache)
        return c

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray, flight: ExternalFlight | None = None) -> StepResult:
        """Advance every running airspace by one decision step (the order of the module
        docstring).

        ``actions``: int ``[B, M]`` in 0–6; entries of empty slots and uncontrollable aircraft
        are ignored.  Airspaces whose episode is over (``done``) stay frozen until reset.
        ``flight``: fly the step elsewhere (steps 2–3, :mod:`~marl_atc.sim.external`) instead of
        in closed form; the rest of the step is the same.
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
        np.copyto(self.last_action, live, where=acting)

        if flight is None:
            # 1–2. commands and the closed-form flight, into the next state
            motion, x1, y1, z1 = self._command_and_fly(live, acting)
            # 3. crashes along the step
            hits = crashes(self, c, self.pair_state.neighbours, motion, acting, x1, y1, z1)
        else:
            hits = self._command_and_fly_external(live, acting, flight)
        any_crash = hits is not None
        if any_crash:
            crashed = self._note_crashes(hits)
        else:
            crashed = np.zeros(acting.shape, bool)
        np.copyto(self._fbuf[DYN], self._next, where=acting)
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
        goal = ok[D_ALT] & ok[D_HDG]
        goal &= ok[D_SPD]
        gone = crashed | exited if any_crash else exited
        gone_any = np.count_nonzero(gone) > 0
        if gone_any:
            self._remove(gone, crashed, exited, goal, any_crash)
        self.freed = gone
        # the efficiency terms' flags, read by the rewards after spawning
        maneuvered = live != 0 if c.rew.maneuver_cost else c.zero
        bad_exit = exited & ~goal if c.rew.exit_cost and gone_any else c.zero

        # 5–6. newcomers, then the geometry of the new instant
        spawned = self._spawn(active & ~limit if done_any or limit_any else None)
        if spawned is None:
            spawned = np.zeros(acting.shape, bool)
            update_pairs(self, self.pair_state, self._c, None, gone_any)
        else:
            if spawned.shape[1] != was_present.shape[1]:  # slots grew during spawning
                pad = ((0, 0), (0, spawned.shape[1] - was_present.shape[1]))
                was_present, was_controllable, crashed, exited, goal = (
                    np.pad(a, pad) for a in (was_present, was_controllable, crashed, exited,
                                             goal))
                maneuvered, bad_exit = (a if np.ndim(a) == 0 else np.pad(a, pad)
                                        for a in (maneuvered, bad_exit))
            # self._c, not c: spawning may have grown the slots, which rebuilds the constants
            update_pairs(self, self.pair_state, self._c, spawned, gone_any)
            abs_d = np.abs(self._diff_stack())   # the newcomers' own; everybody else unchanged

        # 7. rewards of the aircraft present at the step's start, with Φ(s') from step 6
        reward = self._rewards(abs_d, goal, was_present, was_controllable,
                               crashed if any_crash else None, n_conf0, done_any, maneuvered,
                               bad_exit)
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
        nxt = self._next
        self._command(live)
        alt_cmd, hdg_cmd = nxt[ROW_ALT_CMD], nxt[ROW_HDG_CMD]
        motion, x1, y1, z1, h1, vz1 = fly_step(self.x_m, self.y_m, self.z_m, self.heading_deg,
                                               alt_cmd, nxt[ROW_SPD], hdg_cmd,
                                               self.config.airspace, active=acting,
                                               xy_m=self._fbuf[XY], out_xy=nxt[XY])
        if z1 is alt_cmd and h1 is hdg_cmd:
            np.copyto(nxt[Z_HDG], nxt[CMD_Z_HDG])     # [z, heading] = [alt_cmd, heading_cmd]
        else:
            np.copyto(nxt[ROW_Z], z1)
            np.copyto(nxt[ROW_HDG], h1)
        np.copyto(nxt[ROW_VZ], vz1)
        return motion, x1, y1, nxt[ROW_Z]

    def _command(self, live: np.ndarray) -> None:
        """Step 1: the commands (rows ``CMD`` of ``self._next``) take the action deltas of
        ``live`` (``dynamics.apply_actions``, same numbers), clamped, the heading wrapped."""
        c = self._c
        cmd = self._next[CMD]                           # speed, alt_cmd, heading_cmd
        np.add(self._fbuf[CMD], c.action_delta[:, live], out=cmd)
        np.maximum(cmd, c.cmd_lo, out=cmd)
        np.minimum(cmd, c.cmd_hi, out=cmd)
        hdg_cmd = self._next[ROW_HDG_CMD]
        mod360_inplace(hdg_cmd)                         # wrap_deg_360
        np.copyto(hdg_cmd, c.zero, where=hdg_cmd >= c.c360)

    def _command_and_fly_external(self, live: np.ndarray, acting: np.ndarray,
                                  flight: ExternalFlight) -> Crashes | None:
        """Steps 1–3 with the flight elsewhere: the commands as :meth:`_command`, then the end
        state of ``flight.fly`` into the next state (its speed replaces the speed command, see
        :mod:`~marl_atc.sim.external`); returns its crashes."""
        self._command(live)
        flown = flight.fly(self, live, acting)
        nxt = self._next
        for row, value in ((FLOAT_ROW["x_m"], flown.x_m), (FLOAT_ROW["y_m"], flown.y_m),
                           (ROW_Z, flown.z_m), (ROW_HDG, flown.heading_deg),
                           (ROW_SPD, flown.speed_mps), (ROW_VZ, flown.vz_mps)):
            np.copyto(nxt[row], value, where=acting)
        mod360_inplace(nxt[ROW_HDG])
        return flown.crashes

    def _note_crashes(self, hits: Crashes) -> np.ndarray:
        """Write each crashed aircraft's partner into ``crash_with`` and count the crashes per
        airspace in ``crash_events``; returns ``hits.crashed`` ``[B, M]``."""
        bs, is_, js = hits.b, hits.i, hits.j
        self.crash_with[bs, is_] = self.agent_id[bs, js]
        self.crash_with[bs, js] = self.agent_id[bs, is_]
        np.add.at(self.crash_events, bs, 1)
        return hits.crashed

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
                 n_conf0: np.ndarray | None, done_any: bool, maneuvered: np.ndarray | float,
                 bad_exit: np.ndarray | float) -> np.ndarray:
        """Step 7: ``reward.compute`` ``[B, M]`` of the aircraft present at the step's start,
        with Φ(s') of the new state (0 after an exit or a crash: the slot is no longer
        controllable) and Φ(s) from the last update, which it then replaces in ``phi``.
        ``crashed``: None when nobody crashed; ``maneuvered``, ``bad_exit``: see
        :meth:`_safety_cost`."""
        c = self._c
        phi_after = self._potential(abs_d)
        # Φ(s) is 0 in slots that were empty (phi is refreshed with Φ at every update)
        phi_before = np.where(was_present, self.phi, c.zero) if done_any else self.phi
        # the safety terms are paid by controllable and uncontrollable aircraft alike
        safety = self._safety_cost(n_conf0, maneuvered, bad_exit) if c.rew.costs else None
        ps = self.pair_state
        reward = compute_reward(goal, ps.near < c.one if ps.any_c2 else None,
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

    # ------------------------------------------------------------------ records
    def _record(self, gone: np.ndarray, crashed: np.ndarray, exited: np.ndarray,
                goal: np.ndarray) -> None:
        """Note the final state of the aircraft in ``gone`` ``[B, M]`` in the record log
        (``crashed``, ``exited``, ``goal``: their outcome flags ``[B, M]``)."""
        self._log.note(gone, crashed, exited, goal, self._fbuf, self._ibuf, self._bbuf,
                       self.step_count, self.config.airspace.decision_dt_s)

    def finished_records(self, b: int) -> np.ndarray:
        """Structured array (``RECORD_DTYPE``) of every aircraft that left airspace ``b`` in
        its current episode, by exit, crash or truncation, in the order they left."""
        return self._log.finished(b)

    def adjacency(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A_all, A_C1, A_C2)``, each bool ``[B, M, M]`` over present aircraft, no self-loops.

        Fresh arrays: a caller may keep them across steps (the core updates its own pair state
        in place)."""
        p = self.present
        valid = (p[:, :, None] & p[:, None, :]) & offdiag(self.n_slots)
        return valid, self.in_c1 & valid, self.in_c2.copy()
