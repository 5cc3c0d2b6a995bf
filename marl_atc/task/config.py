"""What a task asks of the aircraft: the reward (:class:`RewardConfig`) and what each aircraft
observes (:class:`~marl_atc.sim.obs_spec.ObsSpec`), together a :class:`TaskConfig`.

Neither is physics: the simulator (:mod:`marl_atc.sim`) flies the same aircraft whatever the
task, and the task reads the state it leaves after each step (:class:`~marl_atc.task.Task`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from marl_atc.sim.config import _require
from marl_atc.sim.obs_spec import ObsSpec

__all__ = ["C1_POTENTIALS", "COST_TERMS", "EFFICIENCY_TERMS", "SAFETY_TERMS", "RewardConfig",
           "TaskConfig"]

#: Values of ``RewardConfig.c1_potential``.
C1_POTENTIALS = ("zero", "goal")


@dataclass
class RewardConfig:
    """Reward of eq. 7 plus potential-based shaping (eq. 6, 8, 9), docs/model.md §5."""

    goal_reward: float = 1.0
    conflict_penalty: float = -1.0
    crash_penalty: float = -100.0
    gamma: float = 0.99
    shaping: bool = True
    # Φ = -k·(|z_diff|/alt_step + |s_diff|/speed_step + |h_diff|/heading_step) when alone.
    goal_potential_k: float = 0.1
    # eq. 9 offset b; c1 = b/(2·R_C2), c2 = b/(2·H_C2).
    conflict_potential_b: float = 1.0
    # Φ while a neighbour is in C1 but none in C2.  "zero" is model.md §5 (eq. 8).  "goal" keeps the
    # goal term there: under "zero", entering a neighbour's C1 lifts Φ from -k·(goal distance) to
    # 0, a shaping bonus for approaching traffic (and a penalty for leaving it).
    c1_potential: str = "zero"
    # Predicted-separation potential ("beat it" variant; 0 = docs/model.md): Φ gains
    # −c·max_j clip(1 − max(miss_h/R_C2, |miss_z|/H_C2)/margin, 0, 1) over the neighbours j
    # still approaching (straight-line CPA within SimConfig.cpa_lookahead_s).  A maneuver that
    # widens a predicted miss is rewarded at once instead of only when C2 is (not) entered later.
    predicted_conflict_potential: float = 0.0
    predicted_margin: float = 2.0
    # Safety terms (``conf/reward/safety.yaml``; each <= 0, 0 = off, the paper's reward).  They
    # add to R of every aircraft present at the step's start, *including* one that was
    # uncontrollable (whose paper reward is 0), so both aircraft of a pair pay them; a crash's
    # reward replaces them.  All are read at s' (the step's end).
    # Once per entry into another aircraft's C2: los_penalty × the number of pairs of this
    # aircraft that entered C2 during the step (the core's n_conflicts increment).
    los_penalty: float = 0.0
    # Density-dependent LoS penalty (0 = off, the fixed penalty above): when > 0, the step's
    # los_penalty in an airspace is scaled by clip(n_present / los_penalty_ref_aircraft, 1,
    # los_penalty_scale_max), n_present the aircraft in that airspace at s'.  Why: a heavier
    # penalty helped at 2x and hurt at 1x (docs/variants.md round 10); this keeps the 1x weight
    # and raises it only where the sector is busy, which the policy sees in its neighbours.
    los_penalty_ref_aircraft: float = 0.0
    los_penalty_scale_max: float = 3.0
    # Each step inside C2: intrusion_penalty·(1 − nearest_c2_norm), the depth of the deepest
    # intrusion (0 on the C2 boundary, 1 when the two coincide).
    intrusion_penalty: float = 0.0
    # Each step: predicted_penalty·max_j clip(1 − max(miss_h/R_C2, |miss_z|/H_C2), 0, 1), the depth
    # of the deepest predicted intrusion: straight-line CPA (horizontal t_cpa within
    # SimConfig.cpa_lookahead_s, computed as the "cpa" observation features are) of the
    # neighbours j still approaching (t_cpa > 0); nonzero exactly when that CPA lies inside C2.
    predicted_penalty: float = 0.0
    # Vertical buffer of the predicted-intrusion term, m (0 = the C2 box): its depth is measured
    # in a box of half-height H_C2 + predicted_buffer_z_m.  Why: altitudes sit on the 100 m
    # grid, so many converging pairs are predicted exactly H_C2 apart, no intrusion for the C2
    # box, yet one altitude step from a loss of separation; the buffered MVP rule (mvp_vbuf,
    # MVPConfig.detect_buffer_z_m) resolves them and the students do not (docs/variants.md).
    predicted_buffer_z_m: float = 0.0
    # The predicted-intrusion term also counts the pairs no longer approaching (t_cpa = 0: the
    # CPA is now), at their current separation.  Why: with the buffer, a pair horizontally inside
    # R_C2 and exactly H_C2 apart costs while it converges and nothing once it opens, so a policy
    # returns to its level while still over the other aircraft; 15 of rl_predbuf30's 18 edge
    # steps on three 2x validation days were such opening pairs (docs/variants.md round 17).
    predicted_opening: bool = False
    # Each step an aircraft's own altitude change closed on a neighbour (their vertical distance
    # would be larger had it not moved) that is, at s', horizontally inside R_C2 and within
    # H_C2 + vertical_closing_buffer_z_m vertically: vertical_closing_penalty, once whatever the
    # number of such neighbours.  Why: the students' remaining losses of separation beyond the
    # buffered rule's begin with one step back to the aircraft's level over a neighbour exactly
    # H_C2 away (docs/variants.md round 17); the LoS penalty prices the last of those steps only,
    # this prices every step that closes into the buffered box, the one before it included.
    vertical_closing_penalty: float = 0.0
    vertical_closing_buffer_z_m: float = 100.0
    # Efficiency terms of R (each <= 0, 0 = off), added like the safety terms (a crash replaces
    # them).  Each step a controllable aircraft flies an action other than "no action":
    # maneuver_penalty (the extra-maneuvers metric counts exactly these actions).
    maneuver_penalty: float = 0.0
    # Once, the step an aircraft exits away from its desired altitude, speed or heading (the
    # model.md §2 tolerances at s'): exit_penalty (the correct-exits metric counts the others).
    exit_penalty: float = 0.0

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        _require(self.c1_potential in C1_POTENTIALS,
                 f"reward.c1_potential must be one of {C1_POTENTIALS}, got {self.c1_potential!r}")
        _require(0.0 < self.gamma <= 1.0, f"reward.gamma must be in (0, 1], got {self.gamma!r}")
        _require(self.predicted_conflict_potential >= 0 and self.predicted_margin > 0,
                 "reward.predicted_conflict_potential must be >= 0 and reward.predicted_margin "
                 "> 0")
        for name in ("goal_reward", "conflict_penalty", "crash_penalty", "goal_potential_k",
                     "conflict_potential_b", "predicted_conflict_potential", "predicted_margin",
                     *COST_TERMS):
            _require(math.isfinite(getattr(self, name)), f"reward.{name} must be finite")
        _require(math.isfinite(self.los_penalty_ref_aircraft)
                 and self.los_penalty_ref_aircraft >= 0,
                 f"reward.los_penalty_ref_aircraft must be >= 0 (0 = off), got "
                 f"{self.los_penalty_ref_aircraft!r}")
        _require(math.isfinite(self.los_penalty_scale_max) and self.los_penalty_scale_max >= 1,
                 f"reward.los_penalty_scale_max must be >= 1, got {self.los_penalty_scale_max!r}")
        _require(math.isfinite(self.predicted_buffer_z_m) and self.predicted_buffer_z_m >= 0,
                 f"reward.predicted_buffer_z_m must be >= 0 (0 = the C2 box), got "
                 f"{self.predicted_buffer_z_m!r}")
        _require(math.isfinite(self.vertical_closing_buffer_z_m)
                 and self.vertical_closing_buffer_z_m >= 0,
                 f"reward.vertical_closing_buffer_z_m must be >= 0, got "
                 f"{self.vertical_closing_buffer_z_m!r}")
        for name in COST_TERMS:
            _require(getattr(self, name) <= 0,
                     f"reward.{name} is a cost and must be <= 0, got {getattr(self, name)!r}")

    @property
    def safety(self) -> bool:
        """Whether any safety term is on."""
        return any(getattr(self, name) != 0 for name in SAFETY_TERMS)

    @property
    def costs(self) -> bool:
        """Whether any safety or efficiency term is on."""
        return any(getattr(self, name) != 0 for name in COST_TERMS)


#: The safety terms of ``RewardConfig`` (0 = off).
SAFETY_TERMS = ("los_penalty", "intrusion_penalty", "predicted_penalty",
                "vertical_closing_penalty")
#: The efficiency terms of ``RewardConfig`` (0 = off).
EFFICIENCY_TERMS = ("maneuver_penalty", "exit_penalty")
#: Every cost term of R: each must be <= 0.
COST_TERMS = SAFETY_TERMS + EFFICIENCY_TERMS


@dataclass
class TaskConfig:
    """A task: the reward and the observation settings (the paper's by default)."""

    reward: RewardConfig = field(default_factory=RewardConfig)
    obs: ObsSpec = field(default_factory=ObsSpec)

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        self.reward.validate()
