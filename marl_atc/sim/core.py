"""The batched airspace simulator: B independent airspaces × M aircraft slots.

Everything per aircraft or per pair is an array operation over ``[B, M]`` or ``[B, M, M]``; the
only Python loops run over *events* (spawns, new conflicts), never over aircraft or pairs.

The state is a :class:`~marl_atc.sim.state.SimState` (named, shape-documented fields);
:class:`BatchedAirspace` holds one as ``state`` together with what is not state (the config,
the traffic mode built from it, the step's constants, a scratch buffer), runs the step as a
pipeline of stage functions over the state, and shows the state's fields as its own attributes
(``sim.x_m`` is ``sim.state.x_m``).

Order of one :meth:`BatchedAirspace.step`, one stage each:

1. command: the actions of controllable aircraft change their commands
   (:func:`~marl_atc.sim.command.command`; uncontrollable ones: ignored); under command latency
   (``world.command_delay_steps`` = d) the actions given d steps earlier, and a non-compliant
   aircraft's none (:func:`~marl_atc.sim.command.applied_actions`);
2. fly: the step in closed form (:func:`~marl_atc.sim.command.fly`), or elsewhere
   (:mod:`~marl_atc.sim.external`);
3. crash: 3-D distance < 100 m at the closest approach of each 0.1 s interval (segment CPA,
   :mod:`~marl_atc.sim.crashes`), checked only for pairs close enough at the step's start to
   meet within it;
4. exit: horizontal distance > radius, truncation at the step limit (:mod:`~marl_atc.sim.exits`);
5. spawn: new aircraft (pairs) into other free slots (:mod:`~marl_atc.sim.spawn`);
6. pair geometry at the step's end: C1/C2, adjacency, new conflicts, the uncontrollable rule
   (:func:`~marl_atc.sim.pairs.update_pairs`);

The step computes no reward: what an aircraft is rewarded (and observes) is a task's
(:class:`marl_atc.task.Task`), computed from the state the step leaves and its
:class:`StepResult`.

Performance (``docs/performance.md``): pair quantities are evaluated on a neighbour list (the
pairs within C1 or crash reach plus a 20 km skin, maintained across steps) with the same per-pair
arithmetic as the dense formulas, and the dense ``hdist_m`` / ``dz_abs_m`` /
``nearest_c2_norm`` are computed on first access.  Results are bit-for-bit those of the dense
implementation (``benchmarks/golden.py``).

Slot life cycle: a spawned aircraft takes a free slot; when it exits, crashes or is truncated,
its slot is freed and may not be reused in the same step (``freed`` this step), so that a
leaving aircraft's last transition and a newcomer never share a slot within one step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .command import applied_actions, fly, fly_external
from .config import SimConfig
from .constants import NEIGHBOUR_SKIN_M, StepConstants, step_constants
from .crashes import crashes, note_crashes
from .dynamics import N_ACTIONS, gust_stationary, speed_rows
from .exits import end_episodes, remove
from .external import ExternalFlight
from .layout import D_ALT, D_HDG, D_SPD, DYN, DYN_SLOTS
from .pairs import PresentCPA, cpa_present, offdiag, update_pairs
from .records import OUTCOME_CRASH, OUTCOME_EXIT, OUTCOME_TRUNCATED, RECORD_DTYPE
from .spawn import spawn, sync_queue
from .state import Row, SimState, state_names
from .traffic import traffic_mode

__all__ = ["NEIGHBOUR_SKIN_M", "OUTCOME_CRASH", "OUTCOME_EXIT", "OUTCOME_TRUNCATED",
           "RECORD_DTYPE", "BatchedAirspace", "StepResult"]

#: The names a simulator answers from its state (fields, rows and derived properties).
_STATE_NAMES = state_names()


@dataclass
class StepResult:
    """What one step produced, per slot ``[B, M]`` unless noted.

    Per-slot entries refer to the aircraft that occupied the slot at the step's *start*
    (``was_present``), except ``spawned``, which marks slots that received a new aircraft.
    A slot is never both (a freed slot is not reused in the same step).
    """

    terminated: np.ndarray
    truncated: np.ndarray
    crashed: np.ndarray
    exited: np.ndarray
    was_present: np.ndarray
    was_controllable: np.ndarray
    spawned: np.ndarray
    episode_terminated: np.ndarray  # [B]: no aircraft left and none to come
    episode_truncated: np.ndarray   # [B]: step limit reached
    goal: np.ndarray                # at the desired state at the step's end (model.md §2)
    # int64: the actions given at this step, the controller's choice (0 where ignored: empty
    # slots, uncontrollable aircraft); counted in ``n_actions``, kept in ``last_action``.
    actions: np.ndarray
    # int64: the actions that took effect at this step: ``actions`` in the ideal world; under
    # command latency those given ``world.command_delay_steps`` earlier; 0 for a non-compliant
    # aircraft (``sim.noncompliant``).
    applied: np.ndarray | None = None


@dataclass
class _Flown:
    """What steps 1–4 left for the rest of the step, per slot ``[B, M]`` (padded when the slots
    grow during spawning)."""

    was_present: np.ndarray
    was_controllable: np.ndarray
    crashed: np.ndarray
    exited: np.ndarray
    goal: np.ndarray
    live: np.ndarray                 # the actions given (not ignored)
    applied: np.ndarray              # the actions that took effect

    def pad(self, m: int) -> None:
        """Pad every per-slot entry to ``m`` slots (the new slots empty)."""
        for name, value in vars(self).items():
            if np.ndim(value):
                vars(self)[name] = np.pad(value, ((0, 0), (0, m - value.shape[1])))


class _StateAttr:
    """A field, row or property of the simulator's :class:`~marl_atc.sim.state.SimState` read as
    an attribute of the simulator (``sim.x_m`` is ``sim.state.x_m``), in one lookup: the faces
    and the observation read them many times a step.  Writing one raises, so that a simulator
    never holds a stale copy of a field beside its state (write ``sim.state.<name>``)."""

    __slots__ = ("buffer", "index", "name")

    def __init__(self, name: str):
        self.name = name
        row = vars(SimState).get(name)
        self.buffer, self.index = (row.buffer, row.index) if isinstance(row, Row) else (None, 0)

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        state = obj.__dict__.get("state")
        if state is None:
            raise AttributeError(f"{type(obj).__name__!r} object has no state yet")
        if self.buffer is not None:
            return state.__dict__[self.buffer][self.index]
        fields = state.__dict__
        return fields[self.name] if self.name in fields else getattr(state, self.name)

    def __set__(self, obj, value) -> None:
        raise AttributeError(f"{self.name!r} is a field of the simulator's state: write it as "
                             f"sim.state.{self.name}")


class BatchedAirspace:
    """B airspaces of the paper's experiment, stepped together.

    ``state`` is the :class:`~marl_atc.sim.state.SimState`; its fields are read (and written)
    as attributes of the simulator, named with units, shape ``[B, M]`` (per slot) or
    ``[B, M, M]`` (per ordered pair, ``[b, i, j]`` = aircraft i with respect to j).  ``M``
    (``n_slots``) grows when traffic needs more slots and ``config.grow_slots`` is on.  The step
    updates the arrays in place, except ``in_c1``, ``in_c2``, ``controllable``, ``any_c1``,
    and ``freed``, which are fresh arrays after every step.  ``traffic_mode`` is the
    :class:`~marl_atc.sim.traffic.TrafficMode` of ``config.traffic``, built once.
    """

    def __init__(self, config: SimConfig | None = None, n_airspaces: int = 1):
        self.config = config if config is not None else SimConfig()
        self.config.validate()
        if n_airspaces < 1:
            raise ValueError(f"n_airspaces must be >= 1, got {n_airspaces}")
        self.state = SimState.empty(n_airspaces, self.config.initial_slots,
                                    delay=self.config.world.command_delay_steps,
                                    speed_rows=speed_rows(self.config.world))
        self._consts_cache: StepConstants | None = None
        self._next = np.empty(0)               # the next dynamic state, per step (scratch)
        #: With ``keep_motion`` set, ``last_motion`` holds a copy of the last step's air-track
        #: motion (``dynamics.StepMotion`` or ``ResponseMotion``, fields ``[B, M]``; None after
        #: a step flown elsewhere): what a measurement between decision instants samples with
        #: ``dynamics.position_at`` instead of rebuilding the flight (``evaluation.
        #: flown_track``).  A copy, because the motion's start fields are views of the state,
        #: which the step then overwrites; off by default, so training pays nothing.
        self.keep_motion = False
        self.last_motion = None
        self._spawn_dt = self.config.airspace.decision_dt_s
        # The traffic mode (capacity, queues, entry rule, step limit), one for this config: it
        # reads config.traffic's fields live, and a scenario is loaded (and checked) here once.
        self.traffic_mode = traffic_mode(self.config.traffic)
        self.traffic_mode.prepare(self.config.airspace)
        self._c = self._consts()

    # ------------------------------------------------------------------ reset
    def seed(self, seed: int | None = None, seeds: list[int] | None = None,
             mask: np.ndarray | None = None) -> None:
        """Give each airspace b its own generator: ``SeedSequence([seed, b])``, or
        ``SeedSequence([seeds[b], 0])`` (so ``seeds=[s]`` equals ``seed=s`` with B = 1)."""
        for b in np.flatnonzero(self._mask(mask)):
            if seeds is not None:
                entropy = [int(seeds[b]), 0]
            elif seed is not None:
                entropy = [int(seed), int(b)]
            else:
                entropy = None
            self.state.rngs[b] = np.random.default_rng(np.random.SeedSequence(entropy))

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
        s = self.state
        self._c = self._consts()
        s.clear(mask)
        s.done[mask] = False
        air = self.config.airspace
        world = self.config.world
        gusty = world.wind_gust_std_mps > 0
        for b in np.flatnonzero(mask):
            s.log.clear(b)
            s.queues[b] = self.traffic_mode.airspace_queue(s.rngs[b], air, int(b),
                                                           self.n_airspaces)
            sync_queue(s, b, air.decision_dt_s)
            if gusty:     # the episode's gust starts stationary (drawn after the traffic)
                s.wind_gust_mps[b] = gust_stationary(world, s.rngs[b])
        spawned = self._spawn(mask)
        s = self.state                    # spawning may have grown the slots: a new state
        update_pairs(s, self.config, self._c, spawned)
        return spawned if spawned is not None else np.zeros(s.present.shape, bool)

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
        k = index.size
        cfg = config if config is not None else self.config
        if cfg.airspace != self.config.airspace:
            raise ValueError("a fork must fly the same airspace as its source")
        if out is None or out.n_airspaces != k or out.config is not cfg:
            out = BatchedAirspace(cfg, k)
        if entropy is None:
            rows = [[int(seed), j] for j in range(k)]
        else:
            rows = [[int(v) for v in row] for row in np.asarray(entropy, np.int64).reshape(k, -1)]
        rngs = [np.random.default_rng(np.random.SeedSequence(row)) for row in rows]
        out.state = self.state.take(index, rngs, out=out.state)
        out._c = out._consts()
        # the neighbour list of the copied positions; the copied C2 flags make nothing "new"
        update_pairs(out.state, cfg, out._c, None)
        return out

    # ------------------------------------------------------------------ derived state
    @property
    def nearest_c2_norm(self) -> np.ndarray:
        """``[B, M]`` min over neighbours of max(d_h/R_C2, |dz|/H_C2) (≥ 1 when none is in
        C2, +inf without neighbours); computed on first access after an update."""
        ps = self.state.pair_state
        if ps.nearest_c2_norm is None:
            air = self.config.airspace
            norm = np.maximum(self.hdist_m / air.c2_radius_m, self.dz_abs_m / air.c2_half_height_m)
            ps.nearest_c2_norm = norm.min(axis=2, initial=np.inf)
        return ps.nearest_c2_norm

    def diffs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(z_diff_m, s_diff_mps, h_diff_deg)`` = desired − current, each ``[B, M]``."""
        d = self.state.goal_diffs()
        return d[D_ALT], d[D_SPD], d[D_HDG]

    def present_cpa(self, lookahead_s: float | None = None) -> list[PresentCPA]:
        """The straight-line CPA of every pair of present aircraft at the current state,
        per group of airspaces (``pairs.cpa_present``: ``[B_g, P, P]`` blocks), within
        ``lookahead_s`` (default ``config.cpa_lookahead_s``); computed once per state and
        lookahead, so that the reward's predicted terms and the observation's CPA features
        share it."""
        return cpa_present(self.state, self.config, lookahead_s)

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
        ``flight``: fly the step elsewhere (stages 2–3, :mod:`~marl_atc.sim.external`) instead
        of in closed form; the rest of the step is the same.
        """
        s = self.state
        actions = self._integer_actions(actions)
        c = self._c = self._consts()
        done_any = np.count_nonzero(s.done) > 0
        active = ~s.done
        # the aircraft this step flies (present in a running airspace), i.e. ``was_present``
        acting = s.present & active[:, None] if done_any else s.present.copy()
        live, was_controllable = self._live_actions(actions, acting, c)
        applied = applied_actions(s, live, acting, c)
        crashed, any_crash = self._fly(applied, acting, c, flight)
        s.step_count += active if done_any else 1
        flown, gone_any = self._leave((live, applied), (acting, was_controllable), crashed,
                                      any_crash, c)
        limit = s.step_count >= c.step_limit
        if done_any:
            limit &= active
        # 5–6. newcomers, then the geometry of the new instant
        spawned = self._spawn(active & ~limit if done_any or np.count_nonzero(limit) else None)
        s = self.state                    # spawning may have grown the slots: a new state
        if spawned is None:
            spawned = np.zeros(acting.shape, bool)
            update_pairs(s, self.config, c, None, gone_any)
        else:
            if spawned.shape[1] != acting.shape[1]:     # slots grew during spawning
                flown.pad(spawned.shape[1])
            update_pairs(s, self.config, self._c, spawned, gone_any)
        truncated, ep_term = end_episodes(s, self.traffic_mode, active, limit, flown.was_present,
                                          (flown.crashed, flown.exited, flown.goal),
                                          self.config.airspace.decision_dt_s)
        terminated = flown.crashed | flown.exited if any_crash else flown.exited
        return StepResult(terminated, truncated, flown.crashed, flown.exited,
                          flown.was_present, flown.was_controllable, spawned, ep_term, limit,
                          flown.goal, flown.live, flown.applied)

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

    def _live_actions(self, actions: np.ndarray, acting: np.ndarray,
                      c: StepConstants) -> tuple[np.ndarray, np.ndarray]:
        """``(live, was_controllable)``: the actions given, int64 ``[B, M]`` (0 for empty
        slots, frozen airspaces and uncontrollable aircraft), checked to lie in 0–6, counted in
        ``n_actions`` and kept in ``last_action``; and the controllable aircraft of ``acting``.
        The counts are of what the controller commanded (the metrics' extra maneuvers, the
        maneuver cost), also when latency delays the command or a non-compliant aircraft
        ignores it (:func:`~marl_atc.sim.command.applied_actions` gives what took effect).
        """
        s = self.state
        was_controllable = acting & s.controllable
        live = np.where(was_controllable, actions, 0)
        if live.dtype != np.int64:
            live = live.astype(np.int64)
        # one unsigned comparison finds negative and too-large actions alike
        if np.count_nonzero(live.view(np.uint64) >= c.n_actions):
            raise ValueError(f"actions must lie in 0–{N_ACTIONS - 1}")
        s.n_actions += live.astype(bool)
        np.copyto(s.last_action, live, where=acting)
        return live, was_controllable

    def _fly(self, live: np.ndarray, acting: np.ndarray, c: StepConstants,
             flight: ExternalFlight | None) -> tuple[np.ndarray, bool]:
        """Stages 1–3 (command, fly, crash), then the flown state written into the state for
        the aircraft ``acting``; returns ``(crashed [B, M], whether anybody crashed)``."""
        s = self.state
        if self._next.shape[1:] != s.present.shape:
            self._next = np.empty((len(DYN_SLOTS), *s.present.shape))
        if flight is None:
            motion, x1, y1, z1 = fly(s, self._next, live, acting, c, self.config.airspace,
                                     self.config.world)
            hits = crashes(s, self.config.airspace, c, s.pair_state.neighbours, motion, acting,
                           x1, y1, z1)
            if self.keep_motion:
                self.last_motion = type(motion)(**{
                    f: np.array(getattr(motion, f), copy=True)
                    for f in motion.__dataclass_fields__})
        else:
            self.last_motion = None
            hits = fly_external(s, self._next, live, acting, c, flight, self, self.config.world)
        if hits is not None:
            note_crashes(s, hits)
            crashed = hits.crashed
        else:
            crashed = np.zeros(acting.shape, bool)
        np.copyto(s.fbuf[DYN], self._next, where=acting)
        return crashed, hits is not None

    def _leave(self, actions: tuple[np.ndarray, np.ndarray],
               flew: tuple[np.ndarray, np.ndarray], crashed: np.ndarray, any_crash: bool,
               c: StepConstants) -> tuple[_Flown, bool]:
        """Stage 4: exits (recorded, their slots freed with the crashed ones') and the goal
        flags of the aircraft that flew (``flew``: ``(acting, was_controllable)``; ``actions``:
        the step's ``(given, applied)``); returns them and whether anybody left."""
        s = self.state
        acting = flew[0]
        exited = np.hypot(s.x_m, s.y_m) > c.radius
        exited &= acting
        if any_crash:
            exited &= ~crashed
        abs_d = np.abs(s.goal_diffs())
        ok = abs_d < c.goal_tol
        goal = ok[D_ALT] & ok[D_HDG]
        goal &= ok[D_SPD]
        gone = crashed | exited if any_crash else exited
        gone_any = np.count_nonzero(gone) > 0
        if gone_any:
            remove(s, gone, crashed, exited, goal, any_crash, self.config.airspace.decision_dt_s)
        s.freed = gone
        return _Flown(*flew, crashed, exited, goal, *actions), gone_any

    def _spawn(self, active: np.ndarray | None) -> np.ndarray | None:
        """Stage 5 (:func:`~marl_atc.sim.spawn.spawn`) with this simulator's traffic mode; the
        constants follow when the slots grow."""
        dt = self.config.airspace.decision_dt_s
        if self.traffic_mode.scheduled and self._spawn_dt != dt:
            self._spawn_dt = dt          # the step length was edited: recompute the due steps
            for b in range(self.n_airspaces):
                sync_queue(self.state, b, dt)
        m = self.n_slots
        self.state, spawned = spawn(self.state, self.traffic_mode, dt, self.config.grow_slots,
                                    active, self.config.world.noncompliant_fraction)
        if self.n_slots != m:
            self._c = self._consts()
        return spawned

    # ------------------------------------------------------------------ records
    def finished_records(self, b: int) -> np.ndarray:
        """Structured array (``RECORD_DTYPE``) of every aircraft that left airspace ``b`` in
        its current episode, by exit, crash or truncation, in the order they left."""
        return self.state.log.finished(b)

    def adjacency(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A_all, A_C1, A_C2)``, each bool ``[B, M, M]`` over present aircraft, no self-loops.

        Fresh arrays: a caller may keep them across steps (the core updates its own pair state
        in place)."""
        p = self.present
        valid = (p[:, :, None] & p[:, None, :]) & offdiag(self.n_slots)
        return valid, self.in_c1 & valid, self.in_c2.copy()


# The state's names, as attributes of the simulator (the class body does not restate them).
for _name in sorted(_STATE_NAMES):
    setattr(BatchedAirspace, _name, _StateAttr(_name))
del _name
