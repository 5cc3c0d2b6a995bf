"""Traffic (docs/model.md §4): where an airspace's aircraft come from, one class per mode.

* :mod:`.base`: the spawn record (``SPAWN_FIELDS``), :class:`SpawnQueue` and the
  :class:`TrafficMode` protocol (capacity, queue, entry rule, step limit);
* :mod:`.draws`: pair geometry draws shared by the modes (:func:`draw_pairs`);
* :mod:`.training`, :mod:`.poisson`, :mod:`.scenario`: :class:`TrainingTraffic`,
  :class:`PoissonTraffic`, :class:`ScenarioTraffic`.

:func:`traffic_mode` turns a :class:`~marl_atc.sim.settings.TrafficConfig` into its mode object;
callers ask that object rather than compare ``TrafficConfig.mode`` strings.
"""

from __future__ import annotations

from ..settings import _MODES, TrafficConfig
from .base import ENTRY_TOLERANCE_S, SPAWN_FIELDS, SpawnQueue, TrafficMode, empty_queue
from .draws import draw_pairs
from .poisson import (
    POISSON_SLOTS_PER_DENSITY,
    PoissonTraffic,
    arrival_draw_size,
    arrival_rate_per_s,
    pairs_per_day,
    poisson_queue,
)
from .scenario import ScenarioTraffic, load_scenario, scenario_sources
from .training import TrainingTraffic, training_queue

#: ``TrafficConfig.mode`` name → mode class.
TRAFFIC_MODES: dict[str, type[TrafficMode]] = {
    cls.name: cls for cls in (TrainingTraffic, PoissonTraffic, ScenarioTraffic)}


def traffic_mode(traffic: TrafficConfig) -> TrafficMode:
    """The mode object of ``traffic`` (reading its fields live); ``ValueError`` listing the
    choices when ``traffic.mode`` names none of :data:`TRAFFIC_MODES`."""
    cls = TRAFFIC_MODES.get(traffic.mode) if isinstance(traffic.mode, str) else None
    if cls is None:
        raise ValueError(f"traffic.mode must be one of {tuple(TRAFFIC_MODES)}, got "
                         f"{traffic.mode!r}")
    return cls(traffic)


_MODES.traffic_mode = traffic_mode   # TrafficConfig.validate's view of the modes


__all__ = ["ENTRY_TOLERANCE_S", "POISSON_SLOTS_PER_DENSITY", "SPAWN_FIELDS", "TRAFFIC_MODES",
           "PoissonTraffic", "ScenarioTraffic", "SpawnQueue", "TrafficMode", "TrainingTraffic",
           "arrival_draw_size", "arrival_rate_per_s", "draw_pairs", "empty_queue",
           "load_scenario", "pairs_per_day", "poisson_queue", "scenario_sources", "traffic_mode",
           "training_queue"]
