"""Reward of eq. 7 and the shaping potential of eq. 8–9 (model.md §5), on batched arrays, and the
opt-in cost terms of R: safety (``RewardConfig.los_penalty``, ``intrusion_penalty``,
``predicted_penalty``, ``vertical_closing_penalty``) and efficiency (``maneuver_penalty``,
``exit_penalty``), all in :func:`safety_cost`.

The task (:class:`marl_atc.task.Task`) gets every reward from here: Φ from :func:`potential`
(its goal distance is :func:`~marl_atc.sim.goal.goal_distance_steps` on the stacked goal
differences) and r from :func:`compute`, with the numbers of one ``RewardConfig`` held as
:class:`RewardConstants`; :mod:`~marl_atc.task.terms` supplies the arrays (goal flags, C2 norms,
the CPA blocks) from the simulator's state after the step.
"""

from __future__ import annotations

import numpy as np

from marl_atc.sim.config import AirspaceConfig
from marl_atc.sim.goal import at_goal, goal_distance_steps

from .config import RewardConfig

__all__ = ["RewardConstants", "at_goal", "compute", "goal_distance_steps", "potential",
           "predicted_threat", "safety_cost", "separation_potential", "vertical_closing"]


class RewardConstants:
    """The numbers and switches of one ``RewardConfig`` as :func:`potential` and :func:`compute`
    use them: 0-d arrays (a NumPy call with a 0-d array operand skips converting a Python float,
    ≈ 0.3 µs on small arrays; same values, hence the same results).  The core keeps one per
    config (rebuilt when the config changes); the functions build one from a ``RewardConfig``."""

    def __init__(self, rew: RewardConfig):
        a = np.array
        self.zero, self.one = a(0.0), a(1.0)
        self.goal_reward, self.conflict_penalty = a(rew.goal_reward), a(rew.conflict_penalty)
        self.crash_penalty, self.gamma = a(rew.crash_penalty), a(rew.gamma)
        self.shaping = rew.shaping
        self.neg_k, self.b = a(-rew.goal_potential_k), a(rew.conflict_potential_b)
        self.c1_zero = rew.c1_potential == "zero"
        # the predicted-separation term of Φ is on
        self.separation = rew.predicted_conflict_potential > 0
        # cost terms of R (safety_cost): any on; the LoS count / the CPA / each efficiency term
        # needed
        self.costs = rew.costs
        self.los_cost = rew.los_penalty != 0
        self.predicted_cost = rew.predicted_penalty != 0
        self.maneuver_cost = rew.maneuver_penalty != 0
        self.exit_cost = rew.exit_penalty != 0
        self.closing_cost = rew.vertical_closing_penalty != 0


def _constants(rew: RewardConfig | RewardConstants) -> RewardConstants:
    return rew if isinstance(rew, RewardConstants) else RewardConstants(rew)


def potential(goal_steps: np.ndarray, nearest_c2_norm: np.ndarray | None, any_c1: np.ndarray,
              controllable: np.ndarray, rew: RewardConfig | RewardConstants,
              separation: np.ndarray | None = None) -> np.ndarray:
    """Φ(s) of eq. 8, per aircraft ``[...]``.

    ``goal_steps``: :func:`goal_distance_steps`.  ``nearest_c2_norm``: min over neighbours of
    max(|x|/R_C2, |y|/H_C2) (≥ 1, or +inf, when none is in C2), or None when no aircraft has a
    neighbour in C2 (the eq. 9 pass is skipped).  With c1 = b/(2R_C2), c2 = b/(2H_C2), eq. 9
    equals −b + 2·max(c1|x|, c2|y|) = b·(nearest_c2_norm − 1): −b when the two coincide, 0 on
    the C2 boundary.  ``separation`` (optional, :func:`separation_potential`) is added to Φ of
    controllable aircraft.
    """
    k = _constants(rew)
    phi = k.neg_k * goal_steps
    if k.c1_zero:
        phi = np.where(any_c1, k.zero, phi)
    if nearest_c2_norm is not None:
        phi = np.where(nearest_c2_norm < k.one, k.b * (nearest_c2_norm - k.one), phi)
    if separation is not None:
        phi = phi + separation
    return np.where(controllable, phi, k.zero)


def predicted_threat(t_cpa_s: np.ndarray, miss_h_m: np.ndarray, miss_z_m: np.ndarray,
                     valid_pair: np.ndarray, air: AirspaceConfig, margin: float = 1.0,
                     buffer_z_m: float = 0.0, opening: bool = False) -> np.ndarray:
    """``[B, M]`` from pairwise ``[B, M, M]`` CPA arrays (row = own aircraft, as
    ``observation.cpa_blocks``): ``max_j clip(1 − max(miss_h/R_C2, |miss_z|/H)/margin, 0, 1)``
    over valid pairs still approaching (``t_cpa > 0``; every valid pair with ``opening``, whose
    CPA, clipped to now, is their current separation); 0 without any, where H = H_C2 +
    ``buffer_z_m``.  With ``margin = 1`` and no buffer it is the depth of the deepest predicted
    C2 intrusion (> 0 exactly when the CPA lies in C2); a buffer makes a pair predicted exactly
    H_C2 apart (one altitude step from a loss of separation) a threat too.
    """
    half_height_m = air.c2_half_height_m + buffer_z_m
    closeness = np.maximum(miss_h_m / air.c2_radius_m, np.abs(miss_z_m) / half_height_m)
    threat = np.clip(1.0 - closeness / margin, 0.0, 1.0)
    counted = valid_pair if opening else valid_pair & (t_cpa_s > 0.0)
    threat = np.where(counted, threat, 0.0)
    if threat.shape[-1] == 0:
        return np.zeros(threat.shape[:-1])
    return threat.max(axis=-1)


def vertical_closing(z_before_m: np.ndarray, z_after_m: np.ndarray, hdist_m: np.ndarray,
                     flew: np.ndarray, air: AirspaceConfig, buffer_z_m: float = 100.0
                     ) -> np.ndarray:
    """``[B, M]`` 1.0 where the aircraft's own altitude change during the step closed on a
    neighbour that is, at s', horizontally inside R_C2 and within H_C2 + ``buffer_z_m``
    vertically; else 0.0.  "Closed": their vertical distance at s' is smaller than it would be
    had this aircraft not moved (``|dz + own change| > |dz|``), whatever the neighbour did.

    ``z_before_m``, ``z_after_m``: ``[B, M]`` altitudes at s and s'; ``hdist_m``: ``[B, M, M]``
    horizontal distances at s' (+inf where either slot is empty, and on the diagonal);
    ``flew``: ``[B, M]`` the same aircraft is in the slot at s and s' (present at both, not
    spawned during the step).
    """
    with np.errstate(invalid="ignore"):     # empty slots hold stale or NaN altitudes
        own = np.where(flew, z_after_m - z_before_m, 0.0)
        dz = z_after_m[:, None, :] - z_after_m[:, :, None]          # z_j - z_i at s'
        gap = np.abs(dz)
        closer = np.abs(dz + own[:, :, None]) > gap
        hit = closer & (hdist_m < air.c2_radius_m) & (gap <= air.c2_half_height_m + buffer_z_m)
    return (hit.any(axis=-1) & (own != 0.0)).astype(float)


def separation_potential(t_cpa_s: np.ndarray, miss_h_m: np.ndarray, miss_z_m: np.ndarray,
                         valid_pair: np.ndarray, air: AirspaceConfig, rew: RewardConfig
                         ) -> np.ndarray:
    """The predicted-separation term of Φ, ``[B, M]``: ``−c·predicted_threat(…, margin)``, i.e.
    ``−c·max_j clip(1 − max(miss_h/R_C2, |miss_z|/H_C2)/margin, 0, 1)`` over valid pairs still
    approaching (``t_cpa > 0``); 0 without any.  ``c`` = ``rew.predicted_conflict_potential``
    (0 turns it off), ``margin`` = ``rew.predicted_margin``.
    """
    threat = predicted_threat(t_cpa_s, miss_h_m, miss_z_m, valid_pair, air, rew.predicted_margin)
    return -rew.predicted_conflict_potential * threat


def safety_cost(new_los: np.ndarray, nearest_c2_norm: np.ndarray, predicted_depth: np.ndarray,
                rew: RewardConfig, maneuvered: np.ndarray | float = 0.0,
                bad_exit: np.ndarray | float = 0.0, closing: np.ndarray | float = 0.0
                ) -> np.ndarray:
    """The cost terms of R (``RewardConfig.los_penalty`` …), per aircraft at s':

    ``los_penalty·new_los + intrusion_penalty·clip(1 − nearest_c2_norm, 0, 1)
    + predicted_penalty·predicted_depth + vertical_closing_penalty·closing
    + maneuver_penalty·maneuvered + exit_penalty·bad_exit``.

    ``new_los``: how many pairs of the aircraft entered C2 during the step;
    ``nearest_c2_norm``: min over neighbours of max(d_h/R_C2, d_z/H_C2) (≥ 1, or +inf, outside
    C2: no intrusion cost); ``predicted_depth``: :func:`predicted_threat` with margin 1 (and
    ``RewardConfig.predicted_buffer_z_m``);
    ``maneuvered``: the aircraft was controllable and flew an action other than 0;
    ``bad_exit``: it exited during the step away from its desired state (not :func:`at_goal`);
    ``closing``: :func:`vertical_closing` (0 when its term is off).
    """
    depth = np.clip(1.0 - nearest_c2_norm, 0.0, 1.0)
    cost = (rew.los_penalty * new_los + rew.intrusion_penalty * depth
            + rew.predicted_penalty * predicted_depth)
    if rew.vertical_closing_penalty:
        cost = cost + rew.vertical_closing_penalty * closing
    if rew.maneuver_penalty:
        cost = cost + rew.maneuver_penalty * maneuvered
    if rew.exit_penalty:
        cost = cost + rew.exit_penalty * bad_exit
    return cost


def compute(goal: np.ndarray, in_c2: np.ndarray | None, was_controllable: np.ndarray,
            phi_before: np.ndarray, phi_after: np.ndarray, rew: RewardConfig | RewardConstants,
            crashed: np.ndarray | None = None, safety: np.ndarray | None = None,
            was_present: np.ndarray | None = None) -> np.ndarray:
    """r = R(s, a, s') + γΦ(s') − Φ(s) per aircraft that was present at the step's start,
    ``[B, M]`` (model.md §5).  Priority crash > penalty > goal.

    * R: ``goal`` (at the desired state at s', :func:`at_goal`) pays ``goal_reward``, ``in_c2``
      (a neighbour inside C2 at s'; None: nobody is) ``conflict_penalty`` instead;
    * shaping ``γ·phi_after − phi_before`` (:func:`potential`; ``phi_after`` must already be 0
      for aircraft that left or crashed); 0 with ``RewardConfig.shaping`` off;
    * an aircraft whose action was ignored (not ``was_controllable``) gets neither;
    * ``safety`` (optional, :func:`safety_cost`) is added for every aircraft in ``was_present``,
      controllable or not;
    * ``crashed`` (optional; None: nobody crashed) replaces all of it by ``crash_penalty −
      phi_before`` (``crash_penalty`` alone without shaping).
    """
    k = _constants(rew)
    base = np.where(goal, k.goal_reward, k.zero)
    if in_c2 is not None:
        base = np.where(in_c2, k.conflict_penalty, base)
    if k.shaping:
        shaping = k.gamma * phi_after
        shaping -= phi_before
        base += shaping
    else:
        base += 0.0 * phi_after     # 0·Φ(s'): a no-op for finite Φ, kept as it always was
    r = np.where(was_controllable, base, k.zero)
    if safety is not None:
        r = r + np.where(was_present, safety, k.zero)
    if crashed is None:
        return r
    return np.where(crashed, k.crash_penalty + (-phi_before if k.shaping else 0.0), r)
