"""Typed configuration of the simulation core (docs/model.md §1–5).

Every number the paper leaves open lives here as a dataclass field, with the specified value as the
default.  The dataclasses are plain (no Hydra import); ``marl_atc.training.config`` registers
them as structured-config schemas for the command-line edges.  What an observer sees (intruders,
feature set) is not simulator configuration: it is :class:`marl_atc.sim.obs_spec.ObsSpec`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .settings import CPA_LOOKAHEAD_S, INTRUDER_KINDS, AirspaceConfig, TrafficConfig, _require
from .traffic import traffic_mode

__all__ = ["CPA_LOOKAHEAD_S", "INTRUDER_KINDS", "AirspaceConfig", "SimConfig", "TrafficConfig",
           "WorldConfig"]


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
    # Response: speed, climb/descent and turn reach their commands at limited rates (0 = no
    # limit beyond the ideal model's): the true airspeed moves toward its command at most this
    # fast (m/s²; 0: it jumps to it); the vertical rate is at most this (m/s) besides the
    # flight-path angle; the turn rate at most this (°/s) besides airspace.max_turn_rate_dps.
    # conf/world/bluesky_response.yaml sets BlueSky's (docs/bluesky.md).
    response_accel_mps2: float = 0.0
    response_climb_mps: float = 0.0
    response_turn_dps: float = 0.0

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
        for name in ("response_accel_mps2", "response_climb_mps", "response_turn_dps"):
            value = getattr(self, name)
            try:
                ok = math.isfinite(value) and value >= 0
            except TypeError:
                ok = False
            _require(ok,
                     f"world.{name} must be a finite number >= 0 (0: no limit), got {value!r}")

    @property
    def ideal(self) -> bool:
        """Whether every option is off (the paper's world)."""
        return self == WorldConfig()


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
        return traffic_mode(self.traffic).step_limit(self.airspace)
