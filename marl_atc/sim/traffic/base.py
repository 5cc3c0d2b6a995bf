"""What every traffic mode shares (docs/model.md §4): the spawn record, the queue, the protocol.

A traffic mode (``TrafficConfig.mode``) says where an airspace's aircraft come from: how many one
episode can hold, how an episode's spawn queue is drawn, when queued aircraft enter, and after
how many decision steps the episode is truncated.  The core keeps one mode object per config and
asks it; no caller compares mode names.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..settings import AirspaceConfig, TrafficConfig

#: Columns of an aircraft spawn record (one row per aircraft).
SPAWN_FIELDS = ("t_s", "x_m", "y_m", "z_m", "heading_deg", "speed_mps", "desired_alt_m",
                "desired_speed_mps", "desired_heading_deg", "pair")

#: Slack of the entry test of scheduled aircraft, ``t_s <= step · dt + ENTRY_TOLERANCE_S``: an
#: entry time on a step boundary enters at that step even when it was computed with rounding.
ENTRY_TOLERANCE_S = 1e-9


@dataclass
class SpawnQueue:
    """Aircraft waiting to enter one airspace, in entry order.

    ``table``: float ``[N, len(SPAWN_FIELDS)]``; members of a pair share ``pair`` and ``t_s``.
    In training mode ``t_s`` is ignored: pairs enter when the concurrency cap allows.
    """

    table: np.ndarray
    next_index: int = 0

    @property
    def remaining(self) -> int:
        """Aircraft not yet spawned."""
        return self.table.shape[0] - self.next_index


def empty_queue() -> SpawnQueue:
    """A queue holding no aircraft (``table`` ``[0, len(SPAWN_FIELDS)]``)."""
    return SpawnQueue(np.zeros((0, len(SPAWN_FIELDS))))


class TrafficMode:
    """One traffic mode over the :class:`TrafficConfig` ``traffic``.

    The fields of ``traffic`` are read at every call, not copied, so edits to the config show in
    the next episode (its ``mode`` is not re-read: build a new object for another mode).
    Subclasses set ``name`` and implement :meth:`max_aircraft`, :meth:`slot_capacity` and
    :meth:`queue` (and :meth:`airspace_queue`, when airspaces differ); the entry rule defaults
    to the scheduled one (aircraft enter at their ``t_s``), the step limit to
    ``traffic.step_limit``.
    """

    #: The ``TrafficConfig.mode`` value of this mode.
    name: ClassVar[str]
    #: Whether queued aircraft enter at their ``t_s`` (True) or as the concurrency cap allows.
    scheduled: ClassVar[bool] = True
    #: Whether an episode terminates once nothing is queued and the sector is empty (otherwise
    #: only the step limit ends it).
    ends_when_empty: ClassVar[bool] = True
    #: The ``TrafficConfig`` field that sets the step limit.
    step_limit_from: ClassVar[str] = "step_limit"
    #: Whether training jobs may fly this traffic (``marl_atc.training.config``).
    trainable: ClassVar[bool] = True

    def __init__(self, traffic: TrafficConfig):
        self.traffic = traffic

    def validate(self) -> None:
        """Raise ``ValueError`` when ``traffic`` lacks what this mode needs (default: nothing)."""

    def prepare(self, air: AirspaceConfig) -> None:
        """Read what the mode needs before its first episode, so that a bad traffic source fails
        when the simulator is built rather than at its first reset (default: nothing)."""

    def max_aircraft(self, air: AirspaceConfig) -> int:
        """The most aircraft one episode can hold (PettingZoo's ``possible_agents`` bound)."""
        raise NotImplementedError

    def slot_capacity(self, air: AirspaceConfig) -> int:
        """Slots per airspace for a core whose slots cannot grow, enough that an entering
        aircraft never (Poisson: rarely) has to wait for a free one."""
        raise NotImplementedError

    def queue(self, rng: np.random.Generator, air: AirspaceConfig) -> SpawnQueue:
        """A new episode's spawn queue for one airspace, drawn from that airspace's ``rng``."""
        raise NotImplementedError

    def airspace_queue(self, rng: np.random.Generator, air: AirspaceConfig, airspace: int,
                       n_airspaces: int) -> SpawnQueue:
        """A new episode's spawn queue for airspace ``airspace`` of a simulator of
        ``n_airspaces``, drawn from that airspace's ``rng``: what the core asks at every reset.

        Default: :meth:`queue` (every airspace draws by the same rule from its own generator);
        a mode whose airspaces differ (a per-airspace scenario) overrides it.
        """
        return self.queue(rng, air)

    def step_limit(self, air: AirspaceConfig) -> int:
        """Decision steps after which an episode is truncated."""
        return self.traffic.step_limit

    def due(self, present: np.ndarray, queue_remaining: np.ndarray, spawn_step: np.ndarray,
            step_count: np.ndarray) -> np.ndarray:
        """``[B]`` bool: the airspaces where queued aircraft may enter now.

        ``present``: bool ``[B, M]``; ``queue_remaining``: int ``[B]`` aircraft still queued;
        ``spawn_step``: int ``[B]``, the first step count at which each airspace's next queued
        aircraft is due; ``step_count``: int ``[B]``.
        """
        return spawn_step <= step_count

    def n_entering(self, queue: SpawnQueue, present_row: np.ndarray, now_s: float) -> int:
        """How many aircraft at the head of ``queue`` enter at simulated time ``now_s`` into an
        airspace whose occupied slots are ``present_row`` (bool ``[M]``), before slot limits
        (:meth:`n_fitting`)."""
        times = queue.table[queue.next_index:, 0]
        return int(np.searchsorted(times, now_s + ENTRY_TOLERANCE_S, side="right"))

    def n_fitting(self, n_free: int) -> int:
        """How many entering aircraft take the ``n_free`` free slots of a core whose slots
        cannot grow; the others wait in the queue."""
        return n_free
