"""A decision step flown outside the core: the hook of ``BatchedAirspace.step(actions, flight=)``.

By default the core flies each step in closed form (:mod:`marl_atc.sim.dynamics`) and finds the
crashes along it (:mod:`marl_atc.sim.crashes`).  An :class:`ExternalFlight` replaces exactly
those two stages (steps 2–3 of the core's step order): it is handed the actions that apply and
returns where every aircraft is at the step's end (a :class:`FlownStep`), e.g. read back from
another simulator that flew the step (``marl_atc.evaluation.bluesky_loop``).  Everything else
stays the core's: the commands (step 1: ``alt_cmd_m`` and ``heading_cmd_deg`` move by one grid
step per action, as always), exits, the step limit, spawning from the same traffic queue, the
pair geometry with its conflict counting and uncontrollable rule, the records (and a task's
rewards), now of the externally flown positions.  The core's ``speed_mps`` row holds the speed it is
given, so a flight whose aircraft do not take their commanded speed at once keeps the speed
command itself (``dynamics.apply_valid_actions`` gives the same numbers as the core).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .crashes import Crashes

__all__ = ["ExternalFlight", "FlownStep"]


@dataclass
class FlownStep:
    """Where the aircraft of an externally flown step are at its end, ``[B, M]`` each (SI
    units; only the entries of the slots that flew are read), and its crashes (None: none)."""

    x_m: np.ndarray
    y_m: np.ndarray
    z_m: np.ndarray
    heading_deg: np.ndarray
    speed_mps: np.ndarray
    vz_mps: np.ndarray
    crashes: Crashes | None = None


class ExternalFlight(Protocol):
    """Flies one decision step of the aircraft of an airspace batch somewhere else."""

    def fly(self, sim: Any, actions: np.ndarray, acting: np.ndarray) -> FlownStep:
        """Fly the step from the current state of ``sim`` (the
        :class:`~marl_atc.sim.core.BatchedAirspace` being stepped, which imports this module;
        hence ``Any`` here): ``actions`` int ``[B, M]`` are the
        actions that apply (0 where ignored: empty slots, uncontrollable aircraft), ``acting``
        bool ``[B, M]`` the aircraft that fly it (present in a running airspace)."""
