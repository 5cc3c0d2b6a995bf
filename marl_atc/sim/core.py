"""The batched airspace simulator: B independent airspaces × M aircraft slots.

Everything per aircraft or per pair is an array operation over ``[B, M]`` or ``[B, M, M]``; the
only Python loops run over *events* (spawns, new conflicts), never over aircraft or pairs.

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
from .dynamics import N_ACTIONS, apply_actions, plan_step, position_at, vertical_rate_at_end
from .geometry import cpa_time_and_distance, pairwise_delta, segment_min_distance, wrap_deg_180
from .reward import at_goal, goal_distance_steps, potential, step_reward
from .scenario import load_scenario
from .traffic import SPAWN_FIELDS, SpawnQueue, poisson_queue, training_queue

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

# Per-slot float state, and per-slot integer/bool bookkeeping, grown together with the slots.
_FLOAT_SLOTS = ("x_m", "y_m", "z_m", "heading_deg", "speed_mps", "vz_mps", "alt_cmd_m",
                "heading_cmd_deg", "desired_alt_m", "desired_speed_mps", "desired_heading_deg",
                "entry_time_s", "entry_x_m", "entry_y_m", "entry_z_m", "entry_heading_deg",
                "entry_speed_mps", "phi", "nearest_c2_norm")
_INT_SLOTS = ("agent_id", "pair_id", "entry_step", "n_actions", "n_conflicts", "crash_with")
_NEG_INIT = ("agent_id", "pair_id", "crash_with")
_BOOL_SLOTS = ("present", "controllable", "ever_in_c2", "ever_in_partner_c2", "any_c1")
_PAIR_SLOTS = ("in_c1", "in_c2", "lock", "predicted_ever", "los_ever")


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
    traffic needs more slots and ``config.grow_slots`` is on.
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
        self._allocate(self.n_slots)
        b = n_airspaces
        self.step_count = np.zeros(b, np.int64)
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
        self.queues: list[SpawnQueue] = [SpawnQueue(np.zeros((0, len(SPAWN_FIELDS))))] * b
        self._records: list[list[np.ndarray]] = [[] for _ in range(b)]
        self._scenario_queue: SpawnQueue | None = None
        if self.config.traffic.mode == "scenario":
            self._scenario_queue = load_scenario(self.config.traffic.scenario,
                                                 self.config.airspace)

    # ------------------------------------------------------------------ storage
    def _allocate(self, m: int) -> None:
        b = self.n_airspaces
        for name in _FLOAT_SLOTS:
            setattr(self, name, np.zeros((b, m)))
        for name in _INT_SLOTS:
            setattr(self, name, np.full((b, m), -1 if name in _NEG_INIT else 0,
                                        np.int64))
        for name in _BOOL_SLOTS:
            setattr(self, name, np.zeros((b, m), bool))
        for name in _PAIR_SLOTS:
            setattr(self, name, np.zeros((b, m, m), bool))
        self.nearest_c2_norm[:] = np.inf
        self.freed = np.zeros((b, m), bool)
        self.hdist_m = np.full((b, m, m), np.inf)
        self.dz_abs_m = np.full((b, m, m), np.inf)

    def _grow(self, m_new: int) -> None:
        """Pad every per-slot array to ``m_new`` slots (new slots empty)."""
        old = {name: getattr(self, name) for name in
               _FLOAT_SLOTS + _INT_SLOTS + _BOOL_SLOTS + _PAIR_SLOTS
               + ("freed", "hdist_m", "dz_abs_m")}
        m_old = self.n_slots
        self._allocate(m_new)
        for name, arr in old.items():
            target = getattr(self, name)
            if arr.ndim == 3:
                target[:, :m_old, :m_old] = arr
            else:
                target[:, :m_old] = arr
        self.n_slots = m_new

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
        for name in _FLOAT_SLOTS:
            getattr(self, name)[mask] = 0.0
        self.nearest_c2_norm[mask] = np.inf
        for name in _INT_SLOTS:
            getattr(self, name)[mask] = -1 if name in _NEG_INIT else 0
        for name in _BOOL_SLOTS + _PAIR_SLOTS + ("freed",):
            getattr(self, name)[mask] = False
        self.hdist_m[mask] = np.inf
        self.dz_abs_m[mask] = np.inf
        for arr in (self.step_count, self.n_spawned, self.n_exited, self.n_crashed,
                    self.crash_events, self.los_events, self.los_pairs, self.predicted_pairs):
            arr[mask] = 0
        self.done[mask] = False
        cfg = self.config
        for b in np.flatnonzero(mask):
            self._records[b] = []
            if cfg.traffic.mode == "training":
                self.queues[b] = training_queue(self.rngs[b], cfg.airspace, cfg.traffic)
            elif cfg.traffic.mode == "poisson":
                self.queues[b] = poisson_queue(self.rngs[b], cfg.airspace, cfg.traffic)
            else:
                self.queues[b] = SpawnQueue(self._scenario_queue.table.copy())
            self._sync_queue(b)
        spawned = self._spawn(mask)
        self._update_pairs(spawned)
        self.phi[:] = self._potential()
        return spawned

    # ------------------------------------------------------------------ spawning
    def _sync_queue(self, b: int) -> None:
        q = self.queues[b]
        self.queue_remaining[b] = q.remaining
        self.queue_next_time_s[b] = q.table[q.next_index, 0] if q.remaining else np.inf

    def _spawn(self, active: np.ndarray) -> np.ndarray:
        """Move due aircraft from the queues into free slots; returns the ``spawned`` mask."""
        cfg = self.config
        spawned = np.zeros((self.n_airspaces, self.n_slots), bool)
        now_s = self.step_count * cfg.airspace.decision_dt_s
        n_present = self.present.sum(axis=1)
        if cfg.traffic.mode == "training":
            due = (self.queue_remaining > 0) & (n_present + 2 <= cfg.traffic.max_concurrent)
        else:
            due = self.queue_next_time_s <= now_s + 1e-9
        for b in np.flatnonzero(active & due):
            q = self.queues[b]
            if cfg.traffic.mode == "training":
                n_pairs = max(0, (cfg.traffic.max_concurrent - int(n_present[b])) // 2)
                n_new = min(2 * n_pairs, q.remaining)
            else:
                times = q.table[q.next_index:, 0]
                n_new = int(np.searchsorted(times, now_s[b] + 1e-9, side="right"))
            if n_new == 0:
                continue
            free = np.flatnonzero(~self.present[b] & ~self.freed[b])
            if free.size < n_new:
                if cfg.grow_slots:
                    need = n_new - free.size
                    self._grow(max(2 * self.n_slots, self.n_slots + need))
                    spawned = np.pad(spawned, ((0, 0), (0, self.n_slots - spawned.shape[1])))
                    free = np.flatnonzero(~self.present[b] & ~self.freed[b])
                else:
                    # Fixed slots: whatever does not fit waits; pairs stay together.
                    n_new = free.size - free.size % 2 if cfg.traffic.mode == "training" \
                        else free.size
                    if n_new == 0:
                        continue
            slots = free[:n_new]
            rows = q.table[q.next_index:q.next_index + n_new]
            q.next_index += n_new
            self._place(b, slots, rows, now_s[b])
            self._sync_queue(b)
            spawned[b, slots] = True
        return spawned

    def _place(self, b: int, slots: np.ndarray, rows: np.ndarray, now_s: float) -> None:
        f = {name: rows[:, k] for k, name in enumerate(SPAWN_FIELDS)}
        self.x_m[b, slots] = f["x_m"]
        self.y_m[b, slots] = f["y_m"]
        self.z_m[b, slots] = f["z_m"]
        self.alt_cmd_m[b, slots] = f["z_m"]
        self.heading_deg[b, slots] = f["heading_deg"]
        self.heading_cmd_deg[b, slots] = f["heading_deg"]
        self.speed_mps[b, slots] = f["speed_mps"]
        self.vz_mps[b, slots] = 0.0
        self.desired_alt_m[b, slots] = f["desired_alt_m"]
        self.desired_speed_mps[b, slots] = f["desired_speed_mps"]
        self.desired_heading_deg[b, slots] = f["desired_heading_deg"]
        self.entry_time_s[b, slots] = now_s
        for src, dst in (("x_m", "entry_x_m"), ("y_m", "entry_y_m"), ("z_m", "entry_z_m"),
                         ("heading_deg", "entry_heading_deg"), ("speed_mps", "entry_speed_mps")):
            getattr(self, dst)[b, slots] = f[src]
        self.pair_id[b, slots] = f["pair"].astype(np.int64)
        self.agent_id[b, slots] = self.n_spawned[b] + np.arange(slots.size)
        self.n_spawned[b] += slots.size
        self.entry_step[b, slots] = self.step_count[b]
        self.n_actions[b, slots] = 0
        self.n_conflicts[b, slots] = 0
        self.crash_with[b, slots] = -1
        self.present[b, slots] = True
        self.controllable[b, slots] = True
        self.ever_in_c2[b, slots] = False
        self.ever_in_partner_c2[b, slots] = False

    # ------------------------------------------------------------------ geometry
    def _update_pairs(self, spawned: np.ndarray) -> None:
        """Pairwise geometry at the current instant; new conflicts and the uncontrollable rule."""
        air = self.config.airspace
        dx = pairwise_delta(self.x_m)
        dy = pairwise_delta(self.y_m)
        hd = np.sqrt(dx * dx + dy * dy)
        dz = np.abs(pairwise_delta(self.z_m))
        valid = self.present[:, :, None] & self.present[:, None, :]
        diag = np.arange(self.n_slots)
        valid[:, diag, diag] = False
        hd = np.where(valid, hd, np.inf)
        self.hdist_m = hd
        self.dz_abs_m = dz
        norm = np.maximum(hd / air.c2_radius_m, dz / air.c2_half_height_m)
        in_c2 = norm < 1.0
        self.in_c1 = (hd < air.c1_radius_m) & (dz < air.c1_half_height_m)
        self.nearest_c2_norm = norm.min(axis=2, initial=np.inf)
        self.any_c1 = self.in_c1.any(axis=2)
        new_c2 = in_c2 & ~self.in_c2
        if new_c2.any():
            self._new_conflicts(new_c2)
        self.los_ever |= in_c2
        if not self.config.airspace.uncontrollable_permanent:
            self.lock &= in_c2
        self.in_c2 = in_c2
        self.controllable = self.present & ~self.lock.any(axis=2)
        if self.config.track_predicted_conflicts:
            self._predict_conflicts(dx, dy, valid)

    def _new_conflicts(self, new_c2: np.ndarray) -> None:
        """Count new C2 entries and make one member of each new pair uncontrollable."""
        per_aircraft = new_c2.sum(axis=2)
        self.n_conflicts += per_aircraft
        self.ever_in_c2 |= per_aircraft > 0
        partner = new_c2 & (pairwise_delta(self.pair_id) == 0)
        self.ever_in_partner_c2 |= partner.any(axis=2)
        upper = np.triu(new_c2, k=1)
        bs, is_, js = np.nonzero(upper & ~self.los_ever)
        np.add.at(self.los_pairs, bs, 1)
        bs, is_, js = np.nonzero(upper)
        np.add.at(self.los_events, bs, 1)
        # The seeded choice of who loses control comes from each airspace's own generator.
        for b in np.unique(bs):
            sel = bs == b
            pick_first = self.rngs[b].random(int(sel.sum())) < 0.5
            own = np.where(pick_first, is_[sel], js[sel])
            other = np.where(pick_first, js[sel], is_[sel])
            self.lock[b, own, other] = True

    def _predict_conflicts(self, dx: np.ndarray, dy: np.ndarray, valid: np.ndarray) -> None:
        """State-based CPA (lookahead ``cpa_lookahead_s``) of every pair; counts new pairs whose
        predicted miss falls inside C2 (the IPR denominator)."""
        air = self.config.airspace
        h = np.deg2rad(self.heading_deg)
        vx = pairwise_delta(self.speed_mps * np.sin(h))
        vy = pairwise_delta(self.speed_mps * np.cos(h))
        vz = pairwise_delta(self.vz_mps)
        rel_p = np.stack([np.where(valid, dx, 1e12), dy, pairwise_delta(self.z_m)], axis=-1)
        rel_v = np.stack([vx, vy, vz], axis=-1)
        _, miss = cpa_time_and_distance(rel_p, rel_v, self.config.cpa_lookahead_s)
        pred = (valid & (np.hypot(miss[..., 0], miss[..., 1]) < air.c2_radius_m)
                & (np.abs(miss[..., 2]) < air.c2_half_height_m))
        new = np.triu(pred & ~self.predicted_ever, k=1)
        self.predicted_pairs += new.sum(axis=(1, 2))
        self.predicted_ever |= pred

    # ------------------------------------------------------------------ derived state
    def diffs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(z_diff_m, s_diff_mps, h_diff_deg)`` = desired − current, each ``[B, M]``."""
        return (self.desired_alt_m - self.z_m, self.desired_speed_mps - self.speed_mps,
                wrap_deg_180(self.desired_heading_deg - self.heading_deg))

    def _potential(self) -> np.ndarray:
        z, s, h = self.diffs()
        phi = potential(goal_distance_steps(z, s, h, self.config.airspace),
                        self.nearest_c2_norm, self.any_c1, self.controllable, self.config.reward)
        return np.where(self.present, phi, 0.0)

    def action_mask(self) -> np.ndarray:
        """``[B, M, 7]`` bool: all actions for controllable aircraft (and empty slots, so a
        masked categorical stays finite), only action 0 for uncontrollable ones."""
        mask = np.ones((self.n_airspaces, self.n_slots, N_ACTIONS), bool)
        mask[..., 1:] = ~(self.present & ~self.controllable)[..., None]
        return mask

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray) -> StepResult:
        """Advance every running airspace by one decision step.

        ``actions``: int ``[B, M]`` in 0–6; entries of empty slots and uncontrollable aircraft
        are ignored.  Airspaces whose episode is over (``done``) stay frozen until reset.
        """
        cfg = self.config
        air = cfg.airspace
        actions = np.asarray(actions)
        if actions.shape != (self.n_airspaces, self.n_slots):
            raise ValueError(f"actions must have shape {(self.n_airspaces, self.n_slots)}, got "
                             f"{actions.shape}")
        if not np.issubdtype(actions.dtype, np.integer):
            if not np.all(np.isfinite(actions)):
                raise ValueError("actions contain NaN or infinite values")
            if np.any(actions != np.round(actions)):
                raise ValueError("actions must be integers 0–6")
            actions = actions.astype(np.int64)
        active = ~self.done
        acting = self.present & active[:, None]
        live_actions = np.where(acting & self.controllable, actions, 0)
        if np.any((live_actions < 0) | (live_actions >= N_ACTIONS)):
            raise ValueError(f"actions must lie in 0–{N_ACTIONS - 1}")
        was_present = acting.copy()
        was_controllable = acting & self.controllable
        self.n_actions += (live_actions != 0)
        self.freed[:] = False

        # 1-2. commands and closed-form flight
        alt_cmd, spd_cmd, hdg_cmd = apply_actions(live_actions, self.alt_cmd_m, self.speed_mps,
                                                  self.heading_cmd_deg, air)
        motion = plan_step(self.x_m, self.y_m, self.z_m, self.heading_deg, alt_cmd, spd_cmd,
                           hdg_cmd, air)
        x1, y1, z1, h1 = position_at(motion, air.decision_dt_s, air)
        # Finished phases land exactly on their command (no float drift off the grid).
        h1 = np.where(motion.turn_time_s < air.decision_dt_s, hdg_cmd, h1)
        z1 = np.where(motion.climb_time_s < air.decision_dt_s, alt_cmd, z1)

        # 3. crashes along the step
        crashed = self._crashes(motion, acting)

        upd = acting
        for name, new in (("x_m", x1), ("y_m", y1), ("z_m", z1), ("heading_deg", h1),
                          ("speed_mps", spd_cmd), ("alt_cmd_m", alt_cmd),
                          ("heading_cmd_deg", hdg_cmd),
                          ("vz_mps", vertical_rate_at_end(motion, air))):
            np.copyto(getattr(self, name), new, where=upd)
        self.step_count[active] += 1

        # 4. exits and the step limit
        outside = np.hypot(self.x_m, self.y_m) > air.radius_m
        exited = acting & outside & ~crashed
        limit = active & (self.step_count >= cfg.step_limit)
        z_d, s_d, h_d = self.diffs()
        goal = at_goal(z_d, s_d, h_d, air)
        gone = crashed | exited
        if gone.any():
            self._record(gone, crashed, exited, goal)
        self.n_exited += exited.sum(axis=1)
        self.n_crashed += crashed.sum(axis=1)
        self.present &= ~gone
        self.freed = gone
        pair_gone = gone[:, :, None] | gone[:, None, :]
        for name in ("lock", "in_c2", "los_ever", "predicted_ever"):
            getattr(self, name)[pair_gone] = False
        self.agent_id[gone] = -1

        # 5-6. newcomers, then the geometry of the new instant
        spawned = self._spawn(active & ~limit)
        if spawned.shape[1] != was_present.shape[1]:  # slots grew during spawning
            pad = ((0, 0), (0, spawned.shape[1] - was_present.shape[1]))
            was_present, was_controllable, crashed, exited, goal = (
                np.pad(a, pad) for a in (was_present, was_controllable, crashed, exited, goal))
        self._update_pairs(spawned)

        # 7. rewards; Φ after an exit or crash is 0
        phi_after = self._potential()
        reward = step_reward(crashed, self.nearest_c2_norm < 1.0, goal, was_controllable,
                             np.where(was_present, self.phi, 0.0), phi_after, cfg.reward)
        reward = np.where(was_present, reward, 0.0)
        self.phi = phi_after

        # Truncated aircraft stay present (their last state bootstraps); the airspace freezes.
        truncated = self.present & limit[:, None] & was_present
        if truncated.any():
            self._record(truncated, crashed, exited, goal)
        ep_term = active & ~limit & (self.queue_remaining == 0) & ~self.present.any(axis=1)
        self.done |= ep_term | limit
        return StepResult(reward=reward, terminated=crashed | exited, truncated=truncated,
                          crashed=crashed, exited=exited, was_present=was_present,
                          was_controllable=was_controllable, spawned=spawned,
                          episode_terminated=ep_term, episode_truncated=limit)

    def _crashes(self, motion, acting: np.ndarray) -> np.ndarray:
        """Aircraft whose 3-D distance to another drops below ``crash_distance_m`` during the
        step, found by segment CPA on each tick interval.  Only pairs that could meet within
        the step (start-of-step distances) are sampled."""
        air = self.config.airspace
        dt = air.decision_dt_s
        reach_h = 2.0 * air.speed_max_mps * dt + air.crash_distance_m
        reach_v = 2.0 * air.speed_max_mps * np.sin(np.deg2rad(air.max_flight_path_angle_deg)) \
            * dt + air.crash_distance_m
        crashed = np.zeros_like(acting)
        # hdist_m is +inf for pairs that are not both present, and symmetric: keep i < j.
        bs, is_, js = np.nonzero((self.hdist_m < reach_h) & (self.dz_abs_m < reach_v))
        keep = (is_ < js) & acting[bs, is_] & acting[bs, js]
        bs, is_, js = bs[keep], is_[keep], js[keep]
        if bs.size == 0:
            return crashed
        n_sub = max(1, int(np.ceil(dt / air.tick_s - 1e-9)))
        t = np.linspace(0.0, dt, n_sub + 1)

        def track(slot):
            sub = type(motion)(**{k: getattr(motion, k)[bs, slot][:, None]
                                  for k in motion.__dataclass_fields__})
            x, y, z, _ = position_at(sub, t[None, :], air)
            return np.stack([x, y, z], axis=-1)       # [C, S+1, 3]

        rel = track(js) - track(is_)
        d_min = segment_min_distance(rel[:, :-1], rel[:, 1:]).min(axis=1)
        hit = d_min < air.crash_distance_m
        if hit.any():
            crashed[bs[hit], is_[hit]] = True
            crashed[bs[hit], js[hit]] = True
            self.crash_with[bs[hit], is_[hit]] = self.agent_id[bs[hit], js[hit]]
            self.crash_with[bs[hit], js[hit]] = self.agent_id[bs[hit], is_[hit]]
            np.add.at(self.crash_events, bs[hit], 1)
        return crashed

    # ------------------------------------------------------------------ records
    def _record(self, gone, crashed, exited, goal) -> None:
        bs, ms = np.nonzero(gone)
        rec = np.zeros(bs.size, RECORD_DTYPE)
        for name in ("agent_id", "pair_id", "entry_time_s", "entry_x_m", "entry_y_m",
                     "entry_z_m", "entry_heading_deg", "entry_speed_mps", "desired_alt_m",
                     "desired_speed_mps", "desired_heading_deg", "n_actions", "n_conflicts",
                     "ever_in_c2", "ever_in_partner_c2", "crash_with"):
            rec[name] = getattr(self, name)[bs, ms]
        for src, dst in (("x_m", "end_x_m"), ("y_m", "end_y_m"), ("z_m", "end_z_m"),
                         ("heading_deg", "end_heading_deg"), ("speed_mps", "end_speed_mps")):
            rec[dst] = getattr(self, src)[bs, ms]
        rec["end_time_s"] = self.step_count[bs] * self.config.airspace.decision_dt_s
        rec["outcome"] = np.where(crashed[bs, ms], OUTCOME_CRASH,
                                  np.where(exited[bs, ms], OUTCOME_EXIT, OUTCOME_TRUNCATED))
        rec["correct_exit"] = exited[bs, ms] & goal[bs, ms]
        for b in np.unique(bs):
            self._records[b].append(rec[bs == b])

    def finished_records(self, b: int) -> np.ndarray:
        """Structured array (``RECORD_DTYPE``) of every aircraft that left airspace ``b`` in
        its current episode, by exit, crash or truncation, in the order they left."""
        if not self._records[b]:
            return np.zeros(0, RECORD_DTYPE)
        return np.concatenate(self._records[b])

    def adjacency(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A_all, A_C1, A_C2)``, each bool ``[B, M, M]`` over present aircraft, no self-loops."""
        valid = np.isfinite(self.hdist_m)
        return valid, self.in_c1 & valid, self.in_c2

