"""Memoryless MVP: MVP whose *hold* is decided from the present geometry, not from memory.

Rule-based (a baseline row of its own, and a teacher for imitation; docs/model.md §9).

MVP (:mod:`.mvp`) keeps a pair "in resolution" until it is past its closest point of approach
and out of C2; an aircraft whose conflicts are resolved but not yet past CPA *holds* its
commands (action 0) instead of turning back to its goal.  That flag is memory: two identical
present states can get different actions, so a student that sees only the present cannot
reproduce it (96 % of MVP's resolution steps are such holds).

This controller takes the same MVP action for every aircraft with a current conflict (the
same BlueSky-style detection), and replaces the memory by a rule on what a policy observes:

    hold  ⇔  no current conflict, and some present intruder is *converging* (its horizontal
             closest approach within the lookahead lies in the future) with a straight-line
             horizontal miss below ``hold_factor · margin · R_C2``, whatever the vertical
             separation.

The CPA is the observation's own (``marl_atc.sim.observation.cpa_blocks``: horizontal CPA
clipped to ``[0, lookahead]``), and both rules read the own summaries of the observation
(``obs.summary``: ``converging_miss_h``, ``home_closeness``), so the rule is a function of what
a policy observes.  Ignoring the vertical
separation is the point: MVP mostly resolves by climbing or descending, and a hold that ends
once the pair is vertically clear sends the aircraft straight back to its desired altitude and
into the conflict again (a screen of that variant solved 69 % of conflicts against 88 % here).

A level pair (Δz = 0) decides who climbs by position, not by slot index (``MVPConfig.tie_break
= "position"``: the western aircraft descends): slot indices are invisible to a policy, and
about a fifth of the conflict pair-steps at 1x are such ties.

Anything else flies the nominal controller.  Nothing loops over aircraft or pairs in Python.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from marl_atc.sim.core import BatchedAirspace
from marl_atc.sim.observation import CPA_MISS_CLIP, SurveillancePicture, summary_features

from .mvp import MVPConfig, MVPPolicy, PairGeometry

__all__ = ["DEFAULT_HOLD_FACTOR", "HOLD_RULES", "MVPHoldPolicy", "geometric_hold", "goal_hold",
           "goal_hold_in_sector"]

#: f in the hold rule (module docstring): 1.5 × R' ≈ 15.75 km for the default C2 and margin.
DEFAULT_HOLD_FACTOR = 1.5


def _summary(sim: BatchedAirspace, lookahead_s: float, name: str,
             picture: SurveillancePicture | None) -> np.ndarray:
    # the one column a rule reads: the other summaries' CPA blocks are not computed
    return summary_features(sim, sim.config.airspace, lookahead_s, (name,), picture)[..., 0]


def _check_scale(scale: float) -> None:
    # the summaries are clipped at CPA_MISS_CLIP C2 sizes (a lone aircraft reads exactly that),
    # so a rule with a radius at or beyond the clip could not tell "alone" from "close"
    if not 0.0 < scale < CPA_MISS_CLIP:
        raise ValueError(f"the hold radius must lie in (0, {CPA_MISS_CLIP:g}) C2 sizes "
                         f"(hold_factor x margin), got {scale!r}")


def geometric_hold(sim: BatchedAirspace, scale: float, lookahead_s: float,
                   picture: SurveillancePicture | None = None) -> np.ndarray:
    """``[B, M]`` bool: present aircraft with a present, converging intruder (horizontal CPA
    time within ``(0, lookahead_s]``) whose horizontal miss there is below ``scale`` C2 radii.

    Read off the own summary ``converging_miss_h`` (``observation.summary_features``), so the
    rule is literally a function of what a policy with ``obs.summary`` observes."""
    _check_scale(scale)
    return sim.present & (_summary(sim, lookahead_s, "converging_miss_h", picture) < scale)


def goal_hold(sim: BatchedAirspace, scale: float, lookahead_s: float,
              picture: SurveillancePicture | None = None) -> np.ndarray:
    """``[B, M]`` bool: present aircraft for which returning to the goal now (the closest
    approach of ``observation.goal_cpa_blocks``) brings a present intruder within ``scale``
    C2 radii horizontally and ``scale`` C2 half-heights vertically.

    Read off the own summary ``home_closeness`` (``observation.summary_features``)."""
    _check_scale(scale)
    return sim.present & (_summary(sim, lookahead_s, "home_closeness", picture) < scale)


def goal_hold_in_sector(sim: BatchedAirspace, scale: float, lookahead_s: float,
                        picture: SurveillancePicture | None = None) -> np.ndarray:
    """:func:`goal_hold` over the intruders whose goal CPA comes before the aircraft, flying its
    goal, would leave the sector (the rule column ``home_closeness_in_sector`` of
    ``observation.summary_features``)."""
    _check_scale(scale)
    return sim.present & (_summary(sim, lookahead_s, "home_closeness_in_sector", picture) < scale)


#: Hold rule → (its function, the policy's base name); one table, so a rule cannot lack either.
_RULES = {"horizontal": (geometric_hold, "mvp_hold"), "goal": (goal_hold, "mvp_goalhold"),
          "goal_exit": (goal_hold_in_sector, "mvp_goalhold_exit")}
#: ``"horizontal"``: the rule of the module docstring; ``"goal"``: hold only while flying the
#: goal (desired heading, speed and altitude) from now on would bring some intruder within
#: ``hold_factor`` times R' horizontally *and* H' vertically (``cpa_goal`` features);
#: ``"goal_exit"``: ``"goal"`` over the intruders whose goal CPA lies before the own exit along
#: the goal (a hold for an encounter the aircraft would leave the sector before costs an exit
#: at the wrong state and avoids nothing).
HOLD_RULES = tuple(_RULES)


class MVPHoldPolicy(MVPPolicy):
    """MVP with the memoryless hold rule of the module docstring.

    Args:
        config: the MVP settings (``MVPConfig``; margin and lookahead also set the hold rule);
            its ``tie_break`` is replaced by ``"position"`` (a copy: ``config`` is not changed).
        hold_factor: f, the hold radius in units of R' = margin · R_C2 (must be > 0).
        rule: one of ``HOLD_RULES``.
    """

    def __init__(self, config: MVPConfig | None = None,
                 hold_factor: float = DEFAULT_HOLD_FACTOR, rule: str = "horizontal") -> None:
        config = dataclasses.replace(config if config is not None else MVPConfig(),
                                     tie_break="position")
        super().__init__(config)
        if not (np.isfinite(hold_factor) and hold_factor > 0):
            raise ValueError(f"hold_factor must be a positive number, got {hold_factor!r}")
        if rule not in HOLD_RULES:
            raise ValueError(f"hold rule must be one of {HOLD_RULES}, got {rule!r}")
        self.hold_factor = float(hold_factor)
        _check_scale(self.hold_factor * self.config.margin)
        self.rule = rule
        base = _RULES[rule][1]
        self.name = (base if self.hold_factor == DEFAULT_HOLD_FACTOR
                     else f"{base}_f{self.hold_factor:g}") \
            + ("_inside" if self.config.inside_only else "") \
            + ("_vbuf" if self.config.detect_buffer_z_m > 0 else "")

    def _holding(self, sim: BatchedAirspace, geo: PairGeometry, in_conflict: np.ndarray
                 ) -> np.ndarray:
        scale = self.hold_factor * self.config.margin
        # the step's surveillance picture (MVPPolicy.act drew it), None for the truth
        return _RULES[self.rule][0](sim, scale, self.config.lookahead_s, self._picture) \
            & ~in_conflict
