"""A search teacher: a look-ahead planner on the vectorised core (a rule-based row of its own).

At each decision step the planner asks, for every airspace, what the *base policy* (by default
the hold rule ``mvp_goalhold_inside``) would lead to in the next ``horizon_s`` seconds, and
improves on it where that future loses separation.  It is the rollout algorithm of dynamic
programming (one-step policy improvement by simulation): because the base policy's own action
is always among the candidates and ties keep it, in a deterministic world without newcomers the
planner's look-ahead score is never worse than the base policy's.

1. **Check.** Each airspace is forked (:meth:`~marl_atc.sim.core.BatchedAirspace.fork`: the
   aircraft present now, *no traffic still to come*, the fork's own generators) and flown
   ``horizon_s`` under the base policy.  Aircraft that enter a loss of separation or crash in
   that future are *threatened*.
2. **Candidates.** For each airspace with a threat, up to ``max_aircraft`` threatened,
   controllable aircraft; for each of them, each action ``a`` of the 7 other than the base's
   (action 0 is the "hold" candidate), flown for ``n`` steps (``n`` in ``macro_steps``), after
   which that aircraft flies the base policy again.  Every other aircraft flies the base
   policy throughout.
3. **Score.** Every candidate of every airspace is one airspace of a single forked simulator,
   flown together ``horizon_s``; its score (lower is better, :class:`PlannerConfig`) weighs the
   new losses of separation, crashes, the goal distance left at the horizon, the aircraft that
   left the sector off their goal, and the maneuvers flown.
4. **Rounds.** With ``rounds > 1``, the best candidate is kept and the other threatened
   aircraft's candidates are tried on top of it (one aircraft after the other), while it still
   loses separation.
5. **Act.** Each overridden aircraft flies the first action of the best candidate when that
   scores strictly below the base policy's future; everybody else flies the base policy.  The
   next step plans again from the new state (receding horizon), so a chosen maneuver goes on
   only while it keeps scoring best.

What it knows is what a controller could know: the present aircraft and the true dynamics, not
the aircraft still to enter.  It costs far more than a policy (``benchmarks/run.py --only
planner`` prints its aircraft-decisions per second), so its rows are labelled as a planner.
Nothing loops over aircraft or pairs in Python; the loops run over rollout steps and rounds.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from marl_atc.sim.config import SimConfig
from marl_atc.sim.core import BatchedAirspace
from marl_atc.sim.dynamics import N_ACTIONS
from marl_atc.sim.goal import at_goal, goal_distance_steps

from .base import RngLike

__all__ = ["PlannerConfig", "PlannerPolicy", "PlannerStats", "Rollout", "rollout"]


@dataclass
class PlannerConfig:
    """Settings of :class:`PlannerPolicy` (the ``planner`` block of the evaluation config).

    Attributes:
        horizon_s: how far each candidate is flown ahead (a multiple of the decision step).
        base: baseline name of the base policy flown in the rollouts (and where no threat is).
        macro_steps: a candidate flies its action for each of these many steps, then the base.
        max_aircraft: threatened aircraft per airspace whose candidates are tried (the ones
            with the most losses of separation in the base future first).
        rounds: aircraft whose maneuvers are combined, one after the other (1: the best single
            aircraft's maneuver).
        check_every: steps between the checks of an airspace whose last check found no threat
            (1: every step); an airspace with a threat is checked again at the next step.
        w_los: score per new loss of separation (pair onset) in the horizon.
        w_crash: score per crash.
        w_goal: score per action step of goal distance (|Δz|/100 m + |Δs|/5 m/s + |Δh|/5°) of
            each aircraft at the horizon, or at its exit.
        w_bad_exit: score per aircraft that left the sector off its goal within the horizon.
        w_maneuver: score per non-"no action" command flown in the horizon.
        seed: mixed into the forks' generators (the uncontrollable rule's draws): a fork
            airspace draws from ``SeedSequence([seed, run seed, step, candidate rank])``.
    """

    horizon_s: float = 120.0
    base: str = "mvp_goalhold_inside"
    macro_steps: list[int] = field(default_factory=lambda: [2, 6])
    max_aircraft: int = 4
    rounds: int = 1
    check_every: int = 1
    w_los: float = 1.0
    w_crash: float = 10.0
    w_goal: float = 0.01
    w_bad_exit: float = 0.3
    w_maneuver: float = 0.002
    seed: int = 0

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad setting."""
        if not (np.isfinite(self.horizon_s) and self.horizon_s > 0):
            raise ValueError(f"planner.horizon_s must be > 0, got {self.horizon_s!r}")
        if not self.macro_steps or any(int(n) < 1 for n in self.macro_steps):
            raise ValueError(f"planner.macro_steps must be >= 1 steps each, got "
                             f"{list(self.macro_steps)!r}")
        for name in ("max_aircraft", "rounds", "check_every"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"planner.{name} must be >= 1, got {getattr(self, name)!r}")
        for name in ("w_los", "w_crash", "w_goal", "w_bad_exit", "w_maneuver"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"planner.{name} must be a finite number >= 0, got {v!r}")


@dataclass
class Rollout:
    """What a fork's future held, per fork airspace ``[K]`` unless noted."""

    score: np.ndarray
    los: np.ndarray
    crashes: np.ndarray
    threatened: np.ndarray   # [K, M]: aircraft that lost separation or crashed in it
    los_count: np.ndarray    # [K, M]: each aircraft's new losses of separation


def _rollout_config(config: SimConfig) -> SimConfig:
    # the forks need no IPR bookkeeping (one CPA pass per step less)
    cfg = copy.deepcopy(config)
    cfg.track_predicted_conflicts = False
    return cfg


def rollout(sim: BatchedAirspace, index: np.ndarray, base, n_steps: int, cfg: PlannerConfig,
            override: np.ndarray | None = None, steps: np.ndarray | None = None,
            config: SimConfig | None = None, out: BatchedAirspace | None = None,
            entropy: np.ndarray | None = None) -> tuple[Rollout, BatchedAirspace]:
    """Fly the airspaces ``index`` ``[K]`` of ``sim`` ``n_steps`` ahead on a fork under
    ``base``, and score each future (:class:`PlannerConfig`'s weights).

    ``override``: int ``[K, M]``, an action that slot flies instead of the base's for its first
    ``steps[k, m]`` steps (-1: none).  ``config`` / ``out`` / ``entropy``: see
    ``BatchedAirspace.fork`` (default: ``SeedSequence([cfg.seed, k])``).
    Returns the :class:`Rollout` and the fork (to pass back as ``out``).
    """
    fork = sim.fork(index, seed=cfg.seed, config=config, out=out, entropy=entropy)
    present0 = fork.present.copy()
    conf0 = fork.n_conflicts.copy()
    crash0 = fork.crash_with >= 0
    nact0 = fork.n_actions.copy()
    base.reset(fork, list(range(fork.n_airspaces)))
    for t in range(n_steps):
        if fork.done.all():
            break
        act = base.act(fork, None)
        if override is not None:
            live = (override >= 0) & (steps > t)
            act = np.where(live, override, act)
        fork.step(act)
    los_count = np.where(present0, fork.n_conflicts - conf0, 0)
    crashed = present0 & (fork.crash_with >= 0) & ~crash0
    threatened = (los_count > 0) | crashed
    # goal distance in action steps, from the slot's last state (an exited aircraft's buffer
    # keeps its state at exit: nothing spawns into a fork)
    air = fork.config.airspace
    diffs = fork.diffs()
    steps_left = goal_distance_steps(*diffs, air)
    tol_ok = at_goal(*diffs, air)
    left = present0 & ~fork.present & ~crashed
    score = (cfg.w_los * fork.los_events + cfg.w_crash * fork.crash_events
             + cfg.w_goal * np.where(present0 & ~crashed, steps_left, 0.0).sum(axis=1)
             + cfg.w_bad_exit * (left & ~tol_ok).sum(axis=1)
             + cfg.w_maneuver * np.where(present0, fork.n_actions - nact0, 0).sum(axis=1))
    return Rollout(score, fork.los_events.copy(), fork.crash_events.copy(), threatened,
                   los_count), fork


@dataclass
class PlannerStats:
    """Work counters of a :class:`PlannerPolicy` since its last reset."""

    decisions: int = 0          # aircraft-decisions made (present aircraft per step)
    checks: int = 0             # airspace checks (base futures flown)
    candidates: int = 0         # candidate futures flown
    overridden: int = 0         # aircraft-decisions that differ from the base policy's

    def as_dict(self) -> dict[str, int]:
        return dataclasses.asdict(self)


class PlannerPolicy:
    """The look-ahead planner of the module docstring, over a base policy.

    Args:
        config: its settings (:class:`PlannerConfig`).
        base: the base policy (a :class:`~.base.Policy`); it must keep no memory between
            calls (every hold rule and greedy learned actor qualifies), since the same object
            acts in the real airspace and in the forks.
    """

    def __init__(self, config: PlannerConfig | None, base) -> None:
        self.config = config if config is not None else PlannerConfig()
        self.config.validate()
        self.base = base
        self.name = f"planner[{getattr(base, 'name', 'base')}]"
        self.stats = PlannerStats()
        self._next_check: np.ndarray | None = None
        self._run_seeds: np.ndarray | None = None
        self._fork_config: SimConfig | None = None
        self._fork_source: SimConfig | None = None
        #: After :meth:`act`: ``[B, M]`` the aircraft whose action differs from the base's.
        self.last_overridden: np.ndarray | None = None

    def reset(self, sim: BatchedAirspace, seeds: Sequence[int]) -> None:
        self.stats = PlannerStats()
        self._next_check = np.zeros(sim.n_airspaces, np.int64)
        self._run_seeds = np.asarray([int(s) for s in seeds], np.int64)
        self.base.reset(sim, seeds)

    def _entropy(self, sim: BatchedAirspace, airspaces: np.ndarray, tags: np.ndarray
                 ) -> np.ndarray:
        """``[K, 4]`` fork seeds ``(planner seed, run seed, step, tag)`` of fork airspaces that
        copy ``airspaces`` ``[K]``: a run's look-ahead draws depend on its own evaluation seed
        and state only, never on which other runs share the batch (``base.Policy``)."""
        seeds = self._run_seeds
        if seeds is None or seeds.shape[0] != sim.n_airspaces:
            seeds = np.arange(sim.n_airspaces, dtype=np.int64)
        return np.stack([np.full(airspaces.size, self.config.seed, np.int64), seeds[airspaces],
                         sim.step_count[airspaces], np.asarray(tags, np.int64)], axis=1)

    def _steps(self, sim: BatchedAirspace) -> int:
        dt = sim.config.airspace.decision_dt_s
        return max(1, int(round(self.config.horizon_s / dt)))

    def _config(self, sim: BatchedAirspace) -> SimConfig:
        if self._fork_source is not sim.config:
            self._fork_source = sim.config
            self._fork_config = _rollout_config(sim.config)
        return self._fork_config

    def act(self, sim: BatchedAirspace, rng: RngLike = None) -> np.ndarray:
        cfg = self.config
        b = sim.n_airspaces
        if self._next_check is None or self._next_check.shape[0] != b:
            self._next_check = np.zeros(b, np.int64)
        actions = self.base.act(sim, rng)
        self.last_overridden = np.zeros(actions.shape, bool)
        self.stats.decisions += int(np.count_nonzero(sim.present & ~sim.done[:, None]))
        due = (sim.step_count >= self._next_check) & ~sim.done & sim.controllable.any(axis=1)
        check = np.flatnonzero(due)
        if check.size == 0:
            return actions
        n_steps = self._steps(sim)
        fork_cfg = self._config(sim)
        base_future, _ = rollout(sim, check, self.base, n_steps, cfg, config=fork_cfg,
                                 entropy=self._entropy(sim, check, np.zeros(check.size)))
        self.stats.checks += check.size
        threat = base_future.threatened & sim.controllable[check]
        risky = threat.any(axis=1)
        self._next_check[check] = np.where(risky, sim.step_count[check] + 1,
                                           sim.step_count[check] + cfg.check_every)
        if not risky.any():
            return actions
        rows = np.flatnonzero(risky)
        chosen = self._search(sim, check[rows], actions, threat[rows],
                              base_future.los_count[rows], base_future.score[rows], n_steps,
                              fork_cfg)
        overridden = chosen >= 0
        actions = np.where(overridden, chosen, actions)
        self.last_overridden = overridden
        self.stats.overridden += int(np.count_nonzero(overridden))
        return actions

    def _search(self, sim: BatchedAirspace, airspaces: np.ndarray, base_actions: np.ndarray,
                threat: np.ndarray, los_count: np.ndarray, base_score: np.ndarray,
                n_steps: int, fork_cfg: SimConfig) -> np.ndarray:
        """The first actions of the best candidates of ``airspaces`` ``[R]``: int ``[B, M]``,
        -1 where the base policy's action stands."""
        cfg = self.config
        m = sim.n_slots
        r = airspaces.size
        # threatened aircraft per airspace, most losses of separation first (ties: slot order)
        order = np.argsort(-(los_count + threat * 0.5) * threat, axis=1, kind="stable")
        n_try = np.minimum(threat.sum(axis=1), cfg.max_aircraft)
        macro = np.asarray(sorted({int(n) for n in cfg.macro_steps}), np.int64)
        best_over = np.full((r, m), -1, np.int64)
        best_steps = np.zeros((r, m), np.int64)
        best_score = base_score.copy()
        tried = np.zeros((r, m), bool)
        fork = None
        for round_k in range(cfg.rounds):
            # candidates: (row, slot, action, n) for every untried threatened aircraft
            slot_rank = np.arange(m)[None, :] < n_try[:, None]
            rows_k, rank = np.nonzero(slot_rank)
            slots = order[rows_k, rank]
            keep = ~tried[rows_k, slots]
            rows_k, slots = rows_k[keep], slots[keep]
            if rows_k.size == 0:
                break
            acts = np.arange(N_ACTIONS)
            rr = np.repeat(rows_k, N_ACTIONS * macro.size)
            ss = np.repeat(slots, N_ACTIONS * macro.size)
            aa = np.tile(np.repeat(acts, macro.size), rows_k.size)
            nn = np.tile(macro, rows_k.size * N_ACTIONS)
            # the base's own action flown for n steps differs from the base only while the
            # base would change its mind: keep it out (the base future is the reference)
            differs = aa != base_actions[airspaces[rr], ss]
            rr, ss, aa, nn = rr[differs], ss[differs], aa[differs], nn[differs]
            over = best_over[rr].copy()
            steps = best_steps[rr].copy()
            k = np.arange(rr.size)
            over[k, ss] = aa
            steps[k, ss] = nn
            if fork is not None and fork.n_airspaces != rr.size:
                fork = None
            # each candidate's tag: its rank among its own airspace's candidates of this round
            first_of_row = np.searchsorted(rr, rr, side="left")
            tags = 1 + round_k * N_ACTIONS * len(macro) * m + (k - first_of_row)
            future, fork = rollout(sim, airspaces[rr], self.base, n_steps, cfg, over, steps,
                                   fork_cfg, fork, self._entropy(sim, airspaces[rr], tags))
            self.stats.candidates += rr.size
            # the best candidate per airspace row (first on ties)
            cand_order = np.lexsort((k, future.score, rr))
            first = np.ones(cand_order.size, bool)
            first[1:] = rr[cand_order[1:]] != rr[cand_order[:-1]]
            win = cand_order[first]
            better = future.score[win] < best_score[rr[win]] - 1e-9
            win = win[better]
            wr = rr[win]
            best_score[wr] = future.score[win]
            best_over[wr] = over[win]
            best_steps[wr] = steps[win]
            tried[wr, ss[win]] = True
            # only rows whose best still loses separation go on to a further round
            still = np.zeros(r, bool)
            still[wr] = (future.los[win] + future.crashes[win]) > 0
            n_try = np.where(still, n_try, 0)
            if not still.any():
                break
        chosen = np.full((sim.n_airspaces, m), -1, np.int64)
        chosen[airspaces] = best_over
        return chosen
