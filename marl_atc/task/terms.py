"""Step 7 of :meth:`~marl_atc.sim.core.BatchedAirspace.step`: the reward of every aircraft that
flew the step, from the state after it.

The formulas are :mod:`~marl_atc.sim.reward`'s; this module evaluates them on a
:class:`~.state.SimState`: the potential Φ on the stacked goal differences in one division
pass, the predicted-separation and predicted-intrusion terms on the present pairs
(:func:`~.pairs.present_pair_term`), and the safety costs of the step's new losses of
separation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .layout import D_ALT, D_HDG, D_SPD
from .pairs import present_pair_term
from .reward import compute, potential, predicted_threat, safety_cost, separation_potential

if TYPE_CHECKING:
    from .config import SimConfig
    from .constants import StepConstants
    from .state import SimState

__all__ = ["phi", "rewards", "safety", "separation_term"]


def phi(s: SimState, config: SimConfig, c: StepConstants,
        abs_diff: np.ndarray | None = None) -> np.ndarray:
    """Φ of every slot, ``[B, M]``: ``reward.potential`` (with the predicted-separation term
    when it is on) of the goal distance ``reward.goal_distance_steps``, computed on the stacked
    ``abs_diff`` = |goal differences| ``[3, B, M]`` in one division pass (same operations).
    0 in empty slots, since ``controllable`` implies ``present``."""
    if abs_diff is None:
        abs_diff = np.abs(s.goal_diffs())
    q = abs_diff / c.goal_step
    steps = q[D_ALT] + q[D_SPD]       # |z|/100 + |s|/5 + |h|/5, in that order
    steps += q[D_HDG]
    ps = s.pair_state
    return potential(steps, ps.near if ps.any_c2 else None, s.any_c1, s.controllable, c.rew,
                     separation_term(s, config) if c.rew.separation else None)


def separation_term(s: SimState, config: SimConfig) -> np.ndarray:
    """``reward.separation_potential`` ``[B, M]`` over the present pairs (0 in empty slots,
    where Φ is 0 anyway)."""
    def term(t, miss_h, miss_z, valid):
        return separation_potential(t, miss_h, miss_z, valid, config.airspace, config.reward)

    return present_pair_term(s, config, term)


def safety(s: SimState, config: SimConfig, c: StepConstants, n_conf0: np.ndarray | None,
           maneuvered: np.ndarray | float, bad_exit: np.ndarray | float) -> np.ndarray:
    """``reward.safety_cost`` of every slot at the current state; ``n_conf0``: the
    ``n_conflicts`` at the step's start (None when ``los_penalty`` is off); ``maneuvered``,
    ``bad_exit``: the step's efficiency flags ``[B, M]`` (0 when their term is off)."""
    if n_conf0 is None:
        new_los = c.zero
    else:
        if n_conf0.shape != s.n_conflicts.shape:    # slots grew: the new ones are empty
            n_conf0 = np.pad(n_conf0, ((0, 0), (0, s.n_slots - n_conf0.shape[1])))
        new_los = s.n_conflicts - n_conf0
    if c.rew.predicted_cost:
        def term(t, miss_h, miss_z, valid):
            return predicted_threat(t, miss_h, miss_z, valid, config.airspace)

        depth = present_pair_term(s, config, term)   # an empty slot has no pair: depth 0
    else:
        depth = c.zero
    return safety_cost(new_los, s.pair_state.near, depth, config.reward, maneuvered, bad_exit)


def rewards(s: SimState, config: SimConfig, c: StepConstants, abs_d: np.ndarray,
            goal: np.ndarray, flew: tuple[np.ndarray, np.ndarray], crashed: np.ndarray | None,
            n_conf0: np.ndarray | None, done_any: bool,
            efficiency: tuple[np.ndarray | float, np.ndarray | float]) -> np.ndarray:
    """``reward.compute`` ``[B, M]`` of the aircraft that flew the step (``flew``:
    ``(was_present, was_controllable)``), with Φ(s') of the new state (0 after an exit or a
    crash: the slot is no longer controllable) and Φ(s) from the last update, which it then
    replaces in ``s.phi``.  ``crashed``: None when nobody crashed; ``efficiency``:
    ``(maneuvered, bad_exit)``, see :func:`safety`."""
    was_present, was_controllable = flew
    phi_after = phi(s, config, c, abs_d)
    # Φ(s) is 0 in slots that were empty (phi is refreshed with Φ at every update)
    phi_before = np.where(was_present, s.phi, c.zero) if done_any else s.phi
    # the safety terms are paid by controllable and uncontrollable aircraft alike
    cost = safety(s, config, c, n_conf0, *efficiency) if c.rew.costs else None
    ps = s.pair_state
    reward = compute(goal, ps.near < c.one if ps.any_c2 else None, was_controllable,
                     phi_before, phi_after, c.rew, crashed=crashed, safety=cost,
                     was_present=was_present)
    s.phi = phi_after
    return reward
