"""Typed configuration of the simulation core (docs/model.md §1–5).

Every number the paper leaves open lives here as a dataclass field, with the specified value as the
default.  The dataclasses are plain (no Hydra import); ``marl_atc.training.config`` registers
them as structured-config schemas for the command-line edges.  What an observer sees (intruders,
feature set) is not simulator configuration: it is :class:`marl_atc.sim.obs_spec.ObsSpec`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any


def _require(cond: bool, message: str) -> None:
    if not cond:
        raise ValueError(message)


#: ``ObsSpec.intruder_features`` choices (see ``marl_atc.sim.observation``).
INTRUDER_KINDS = ("basic", "cpa", "cpa_goal", "cpa_goal_body")
#: Default straight-line CPA horizon, seconds: the core's (``SimConfig.cpa_lookahead_s``) and
#: the observation's (``ObsSpec.cpa_lookahead_s``).
CPA_LOOKAHEAD_S = 300.0


@dataclass
class AirspaceConfig:
    """Geometry, flight envelope, point-mass dynamics and separation volumes (model.md §1–3)."""

    radius_m: float = 150_000.0
    alt_min_m: float = 6000.0
    alt_max_m: float = 10000.0
    speed_min_mps: float = 215.0
    speed_max_mps: float = 250.0
    decision_dt_s: float = 5.0
    # Only used to sub-sample each step for crash detection and by the reference integrator.
    tick_s: float = 0.1
    max_turn_rate_dps: float = 1.5
    max_flight_path_angle_deg: float = 7.5
    alt_step_m: float = 100.0
    # Choice (model.md §2): 5 m/s, not the paper's "5 kts", so the 5 m/s speed grid is reachable.
    speed_step_mps: float = 5.0
    heading_step_deg: float = 5.0
    c1_radius_m: float = 30_000.0
    c1_half_height_m: float = 1200.0
    c2_radius_m: float = 10_000.0
    c2_half_height_m: float = 600.0
    crash_distance_m: float = 100.0
    # Choice (docs/model.md §3): an uncontrollable aircraft regains control once its pair leaves C2.
    uncontrollable_permanent: bool = False
    goal_alt_tol_m: float = 50.0
    goal_speed_tol_mps: float = 2.5
    goal_heading_tol_deg: float = 2.5

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        for name in ("radius_m", "decision_dt_s", "tick_s", "max_turn_rate_dps", "alt_step_m",
                     "speed_step_mps", "heading_step_deg", "c1_radius_m", "c1_half_height_m",
                     "c2_radius_m", "c2_half_height_m", "crash_distance_m"):
            value = getattr(self, name)
            _require(math.isfinite(value) and value > 0,
                     f"airspace.{name} must be a positive number, got {value!r}")
        _require(0 < self.max_flight_path_angle_deg < 90,
                 f"airspace.max_flight_path_angle_deg must be in (0, 90), got "
                 f"{self.max_flight_path_angle_deg!r}")
        _require(self.alt_min_m < self.alt_max_m, "airspace.alt_min_m must be below alt_max_m")
        _require(0 < self.speed_min_mps < self.speed_max_mps,
                 "airspace.speed_min_mps must be positive and below speed_max_mps")
        _require(self.c2_radius_m <= self.c1_radius_m and
                 self.c2_half_height_m <= self.c1_half_height_m,
                 "airspace C2 must lie inside C1 (c2_radius_m <= c1_radius_m, "
                 "c2_half_height_m <= c1_half_height_m)")
        _require(self.tick_s <= self.decision_dt_s, "airspace.tick_s must not exceed decision_dt_s")


@dataclass
class WorldConfig:
    """What the world does that the paper's ideal one does not (docs/design.md, "World
    options").  Every default is the ideal world, so a default config flies bit for bit as
    before; each option is off at 0.  What changes the flight belongs here; what changes what a
    controller sees (surveillance noise, dropped intruders) belongs to the observation
    (``ObsSpec``), and the metrics always read the truth."""

    # Command latency: a command takes effect this many decision steps after it is given.
    command_delay_steps: int = 0
    # Non-compliance: each aircraft is drawn at entry (from its airspace's generator, only when
    # this is > 0) to ignore every command with this probability (a pilot who does not respond).
    noncompliant_fraction: float = 0.0
    # Wind: a uniform field (m/s toward east / north) plus a random variation per airspace, a
    # first-order Gauss-Markov process of this standard deviation and correlation time, that
    # displaces every aircraft (ground track = air track + wind).
    wind_east_mps: float = 0.0
    wind_north_mps: float = 0.0
    wind_gust_std_mps: float = 0.0
    wind_gust_tau_s: float = 600.0

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        _require(isinstance(self.command_delay_steps, int) and self.command_delay_steps >= 0,
                 f"world.command_delay_steps must be an integer >= 0, got "
                 f"{self.command_delay_steps!r}")
        _require(0.0 <= self.noncompliant_fraction <= 1.0,
                 f"world.noncompliant_fraction must be in [0, 1], got "
                 f"{self.noncompliant_fraction!r}")
        for name in ("wind_east_mps", "wind_north_mps", "wind_gust_std_mps"):
            _require(math.isfinite(getattr(self, name)), f"world.{name} must be finite")
        _require(self.wind_gust_std_mps >= 0, "world.wind_gust_std_mps must be >= 0")
        _require(math.isfinite(self.wind_gust_tau_s) and self.wind_gust_tau_s > 0,
                 "world.wind_gust_tau_s must be positive")

    @property
    def ideal(self) -> bool:
        """Whether every option is off (the paper's world)."""
        return self == WorldConfig()


@dataclass
class TrafficConfig:
    """Where aircraft come from (docs/model.md §4).

    ``mode``: ``"training"`` (≤ ``max_concurrent`` at once, pairs, stop after ``max_total``),
    ``"poisson"`` (the 24-hour day at ``density``) or ``"scenario"`` (a user-given list); each
    is a class of :mod:`marl_atc.sim.traffic` (``traffic_mode(config)``).
    """

    mode: str = "training"
    max_concurrent: int = 10
    max_total: int = 30
    # Choice: the training episode is truncated after this many decision steps (5000 s).
    step_limit: int = 1000
    density: float = 1.0
    # Poisson traffic only: when set, every episode of every airspace draws its density
    # uniformly from [density, density_max] (training on mixed density; evaluation days leave
    # it None and fly exactly ``density``).
    density_max: float | None = None
    # 1× = 650 pairs (≈ 1300 overflights) a day; the "paper_count" traffic preset sets ≈ 0.68×.
    pairs_per_day_at_1x: float = 650.0
    duration_s: float = 86_400.0
    # Choice: reject pair draws whose collision would come sooner than this after entry.
    min_warning_time_s: float = 120.0
    desired_heading_offset_max_deg: float = 30.0
    # Scenario mode: a YAML/CSV path, or a list of aircraft dicts; or a list of those, one per
    # airspace (its length must equal the simulator's number of airspaces; see
    # ``marl_atc.sim.traffic.scenario``).
    scenario: Any = None

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        # Imported here: the traffic package is built on these config classes.
        from .traffic import traffic_mode

        mode = traffic_mode(self)  # unknown mode names raise, listing the choices
        _require(math.isfinite(self.density) and self.density >= 0,
                 f"traffic.density must be a non-negative number, got {self.density!r}")
        _require(self.density_max is None or (math.isfinite(self.density_max)
                                              and self.density_max >= self.density),
                 f"traffic.density_max must be null or >= traffic.density, got "
                 f"{self.density_max!r}")
        _require(self.max_concurrent >= 2, "traffic.max_concurrent must be >= 2 (pairs)")
        _require(self.max_total >= 2, "traffic.max_total must be >= 2 (pairs)")
        _require(self.step_limit >= 1, "traffic.step_limit must be >= 1")
        _require(self.duration_s > 0, "traffic.duration_s must be positive")
        _require(self.pairs_per_day_at_1x > 0, "traffic.pairs_per_day_at_1x must be positive")
        _require(self.min_warning_time_s >= 0, "traffic.min_warning_time_s must be >= 0")
        mode.validate()


@dataclass
class SimConfig:
    """Everything the batched simulation core needs."""

    airspace: AirspaceConfig = field(default_factory=AirspaceConfig)
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    # The world's departures from the ideal one (all off by default).
    world: WorldConfig = field(default_factory=WorldConfig)
    # Slots per airspace at start; the core grows them when traffic needs more (``grow_slots``).
    initial_slots: int = 16
    grow_slots: bool = True
    # Per-pair CPA prediction for the IPR metric (costs time; evaluation turns it on).
    track_predicted_conflicts: bool = False
    # The core's straight-line CPA horizon: the IPR metric's predicted conflicts and the
    # predicted-separation reward terms.  The observation's CPA features have their own,
    # ObsSpec.cpa_lookahead_s (same default).
    cpa_lookahead_s: float = CPA_LOOKAHEAD_S

    def validate(self) -> None:
        """Validate every sub-config; raise ``ValueError`` naming the problem."""
        self.airspace.validate()
        self.traffic.validate()
        self.world.validate()
        _require(self.initial_slots >= 2, "initial_slots must be >= 2")
        _require(self.cpa_lookahead_s > 0, "cpa_lookahead_s must be positive")

    @property
    def step_limit(self) -> int:
        """Decision steps after which an episode is truncated (the traffic mode's)."""
        from .traffic import traffic_mode  # here: the traffic package imports this module

        return traffic_mode(self.traffic).step_limit(self.airspace)
