"""The plain settings the simulator's parts are built on: the airspace (geometry, envelope,
separation volumes) and the traffic (docs/model.md §1–4), with the validation helper.

This module imports nothing of :mod:`marl_atc.sim`: the traffic package builds its modes on these
classes, and :mod:`marl_atc.sim.config` (``SimConfig``, which imports the traffic package)
re-exports them.  A traffic mode's own checks reach ``TrafficConfig.validate`` through
:data:`_MODES`, which the traffic package fills when it is imported (so no import runs from here
to it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["CPA_LOOKAHEAD_S", "INTRUDER_KINDS", "AirspaceConfig", "TrafficConfig"]


def _require(cond: bool, message: str) -> None:
    if not cond:
        raise ValueError(message)


#: ``ObsSpec.intruder_features`` choices (see ``marl_atc.sim.observation``).
INTRUDER_KINDS = ("basic", "cpa", "cpa_goal", "cpa_goal_body")
#: Default straight-line CPA horizon, seconds: the core's (``SimConfig.cpa_lookahead_s``) and
#: the observation's (``ObsSpec.cpa_lookahead_s``).
CPA_LOOKAHEAD_S = 300.0


class _ModeLookup:
    """Where ``TrafficConfig.validate`` finds the traffic modes: ``marl_atc.sim.traffic``
    installs its ``traffic_mode`` here when it is imported."""

    def __init__(self) -> None:
        self.traffic_mode: Callable[[Any], Any] | None = None

    def lookup(self, traffic: TrafficConfig) -> Any:
        # Importing anything of marl_atc.sim imports the traffic package first (the package's
        # __init__ imports sim.config, which imports it), so this is always installed.
        if self.traffic_mode is None:
            raise RuntimeError("marl_atc.sim.traffic is not imported: import marl_atc.sim")
        return self.traffic_mode(traffic)


_MODES = _ModeLookup()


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
    # Poisson traffic only: the fraction of arrivals that are groups of 3 to group_size_max
    # aircraft converging on one point (``traffic.draws.draw_groups``) instead of pairs (0 = the
    # paper's pairs only; evaluation days keep 0).  Why: the training traffic had only pairs,
    # and the students fail on multi-aircraft encounters they never met (docs/variants.md).
    group_fraction: float = 0.0
    group_size_max: int = 4
    # Members of a group pass the common point at its meeting time plus a uniform offset in
    # [-group_time_spread_s, +group_time_spread_s] (0: all at once).
    group_time_spread_s: float = 0.0

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        mode = _MODES.lookup(self)  # unknown mode names raise, listing the choices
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
        _require(math.isfinite(self.group_fraction) and 0.0 <= self.group_fraction <= 1.0,
                 f"traffic.group_fraction must be in [0, 1], got {self.group_fraction!r}")
        _require(isinstance(self.group_size_max, int) and self.group_size_max >= 3,
                 f"traffic.group_size_max must be an integer >= 3, got {self.group_size_max!r}")
        _require(math.isfinite(self.group_time_spread_s) and self.group_time_spread_s >= 0,
                 f"traffic.group_time_spread_s must be >= 0, got {self.group_time_spread_s!r}")
        mode.validate()
