"""The reward terms of one step evaluated on the simulator's state after it
(:class:`~marl_atc.sim.state.SimState`): the potential Φ on the stacked goal differences in one
division pass, the predicted-separation and predicted-intrusion terms on the present pairs
(:func:`~marl_atc.sim.pairs.present_pair_term`), the safety costs of the step's new losses of
separation, and r.  The formulas are :mod:`~marl_atc.task.reward`'s.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from marl_atc.sim.layout import D_ALT, D_HDG, D_SPD, GOAL_SLOTS
from marl_atc.sim.pairs import present_pair_term

from .reward import (
    RewardConstants,
    compute,
    potential,
    predicted_threat,
    safety_cost,
    separation_potential,
    vertical_closing,
)

if TYPE_CHECKING:
    from marl_atc.sim.config import AirspaceConfig, SimConfig
    from marl_atc.sim.state import SimState

    from .config import RewardConfig

__all__ = ["TermConstants", "closing", "grown_slots", "los_scale", "phi", "rewards", "safety",
           "separation_term"]


class TermConstants:
    """The reward's numbers as arrays for ``m`` slots: the :class:`~.reward.RewardConstants` of
    ``rew`` and the goal grid ``[3, 1, M]`` (rows ``layout.GOAL_SLOTS``: altitude, heading,
    speed steps), so that Φ divides the stacked goal differences in one pass."""

    def __init__(self, rew: RewardConfig, air: AirspaceConfig):
        self.rew = RewardConstants(rew)
        self.zero, self.one = np.array(0.0), np.array(1.0)
        grid = {"z_m": air.alt_step_m, "heading_deg": air.heading_step_deg,
                "speed_mps": air.speed_step_mps}
        self.goal_step = np.array([grid[have] for _, have in GOAL_SLOTS])[:, None, None]


def phi(s: SimState, sim_cfg: SimConfig, rew: RewardConfig, c: TermConstants,
        abs_diff: np.ndarray | None = None) -> np.ndarray:
    """Φ of every slot, ``[B, M]``: ``reward.potential`` (with the predicted-separation term
    when it is on) of the goal distance ``goal_distance_steps``, computed on the stacked
    ``abs_diff`` = |goal differences| ``[3, B, M]`` in one division pass (same operations).
    0 in empty slots, since ``controllable`` implies ``present``."""
    if abs_diff is None:
        abs_diff = np.abs(s.goal_diffs())
    q = abs_diff / c.goal_step
    steps = q[D_ALT] + q[D_SPD]       # |z|/100 + |s|/5 + |h|/5, in that order
    steps += q[D_HDG]
    ps = s.pair_state
    return potential(steps, ps.near if ps.any_c2 else None, s.any_c1, s.controllable, c.rew,
                     separation_term(s, sim_cfg, rew) if c.rew.separation else None)


def separation_term(s: SimState, sim_cfg: SimConfig, rew: RewardConfig) -> np.ndarray:
    """``reward.separation_potential`` ``[B, M]`` over the present pairs (0 in empty slots,
    where Φ is 0 anyway)."""
    def term(t, miss_h, miss_z, valid):
        return separation_potential(t, miss_h, miss_z, valid, sim_cfg.airspace, rew)

    return present_pair_term(s, sim_cfg, term)


def grown_slots(a: np.ndarray, m: int, fill: float = 0.0) -> np.ndarray:
    """``a`` ``[B, M0]``, kept from a step's start, padded with ``fill`` to ``m`` slots when the
    slots grew during the step (the new ones were empty); ``a`` itself otherwise."""
    if a.shape[1] == m:
        return a
    return np.pad(a, ((0, 0), (0, m - a.shape[1])), constant_values=fill)


def closing(s: SimState, rew: RewardConfig, air: AirspaceConfig, z0_m: np.ndarray,
            flew: np.ndarray) -> np.ndarray:
    """``reward.vertical_closing`` ``[B, M]`` of the step that led to ``s``: ``z0_m`` the
    altitudes at its start (padded with NaN when the slots grew), ``flew`` the slots whose
    aircraft is the same at both ends."""
    z0_m = grown_slots(z0_m, s.n_slots, np.nan)
    return vertical_closing(z0_m, s.z_m, s.hdist_m, flew, air, rew.vertical_closing_buffer_z_m)


def safety(s: SimState, sim_cfg: SimConfig, rew: RewardConfig, c: TermConstants,
           n_conf0: np.ndarray | None, maneuvered: np.ndarray | float,
           bad_exit: np.ndarray | float, closed: np.ndarray | float = 0.0) -> np.ndarray:
    """``reward.safety_cost`` of every slot at the current state; ``n_conf0``: the
    ``n_conflicts`` at the step's start (None when ``los_penalty`` is off); ``maneuvered``,
    ``bad_exit``: the step's efficiency flags ``[B, M]`` (0 when their term is off);
    ``closed``: :func:`closing` (0 when its term is off)."""
    if n_conf0 is None:
        new_los = c.zero
    else:
        new_los = s.n_conflicts - grown_slots(n_conf0, s.n_slots)
        if rew.los_penalty_ref_aircraft > 0:
            new_los = new_los * los_scale(s.present, rew)
    if c.rew.predicted_cost:
        def term(t, miss_h, miss_z, valid):
            return predicted_threat(t, miss_h, miss_z, valid, sim_cfg.airspace,
                                    buffer_z_m=rew.predicted_buffer_z_m,
                                    opening=rew.predicted_opening)

        depth = present_pair_term(s, sim_cfg, term)   # an empty slot has no pair: depth 0
    else:
        depth = c.zero
    return safety_cost(new_los, s.pair_state.near, depth, rew, maneuvered, bad_exit, closed)


def los_scale(present: np.ndarray, rew: RewardConfig) -> np.ndarray:
    """The density-dependent LoS weight ``[B, 1]``: clip(aircraft present in the airspace /
    ``rew.los_penalty_ref_aircraft``, 1, ``rew.los_penalty_scale_max``); ``present`` ``[B, M]``."""
    n_present = np.count_nonzero(present, axis=1)[:, None]
    return np.clip(n_present / rew.los_penalty_ref_aircraft, 1.0, rew.los_penalty_scale_max)


def rewards(s: SimState, sim_cfg: SimConfig, rew: RewardConfig, c: TermConstants,
            phi_before: np.ndarray, flew: tuple[np.ndarray, np.ndarray, np.ndarray],
            crashed: np.ndarray | None, n_conf0: np.ndarray | None,
            efficiency: tuple[np.ndarray | float, np.ndarray | float],
            closed: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``(r, Φ(s'))``, each ``[B, M]``: ``reward.compute`` of the aircraft that flew the step
    (``flew``: ``(was_present, was_controllable, goal)``, the last their goal flags at s'), with
    Φ(s') of the new state (0 after an exit or a crash: the slot is no longer controllable) and
    ``phi_before`` = Φ(s) (0 where the slot was empty).  ``crashed``: None when nobody crashed;
    ``efficiency``: ``(maneuvered, bad_exit)`` and ``closed``, see :func:`safety`."""
    was_present, was_controllable, goal = flew
    phi_after = phi(s, sim_cfg, rew, c)
    # the safety terms are paid by controllable and uncontrollable aircraft alike
    cost = safety(s, sim_cfg, rew, c, n_conf0, *efficiency, closed) if c.rew.costs else None
    ps = s.pair_state
    reward = compute(goal, ps.near < c.one if ps.any_c2 else None, was_controllable,
                     phi_before, phi_after, c.rew, crashed=crashed, safety=cost,
                     was_present=was_present)
    return reward, phi_after
