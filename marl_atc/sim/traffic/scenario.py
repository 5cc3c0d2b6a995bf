"""Scenario traffic (docs/model.md §4): a user-given list of aircraft with entry time, state and
desired state.

A scenario replays an encounter exactly.  Each aircraft is a mapping with the keys

``t_s`` (entry time, s; default 0), ``x_m``, ``y_m``, ``z_m``, ``heading_deg``, ``speed_mps``,
``desired_alt_m``, ``desired_speed_mps``, ``desired_heading_deg`` and optionally ``pair`` (an
integer id grouping aircraft for the pair metrics; default: its own index).

Sources: a Python list of such mappings, a YAML file holding that list (or ``{aircraft: [...]}``),
or a CSV file with those column names.  Entry positions may lie anywhere inside the airspace.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..config import AirspaceConfig, TrafficConfig
from .base import SPAWN_FIELDS, SpawnQueue, TrafficMode

_REQUIRED = ("x_m", "y_m", "z_m", "heading_deg", "speed_mps", "desired_alt_m",
             "desired_speed_mps", "desired_heading_deg")


def _load_file(path: Path) -> list[Mapping[str, Any]]:
    if not path.exists():
        raise FileNotFoundError(f"scenario file not found: {path}")
    if path.suffix.lower() == ".csv":
        with path.open(newline="") as fh:
            return list(csv.DictReader(fh))
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        data = yaml.safe_load(path.read_text())
        if isinstance(data, Mapping):
            data = data.get("aircraft")
        if not isinstance(data, list):
            raise ValueError(f"scenario file {path} must hold a list of aircraft "
                             "(or a mapping with key 'aircraft')")
        return data
    raise ValueError(f"scenario file {path}: unknown format (use .yaml, .yml or .csv)")


def load_scenario(source: Any, air: AirspaceConfig) -> SpawnQueue:
    """Turn a scenario source (list, YAML or CSV path) into a :class:`SpawnQueue`.

    Raises ``ValueError`` naming the aircraft and field that is missing or out of range.
    """
    if isinstance(source, (str, Path)):
        items = _load_file(Path(source))
    elif isinstance(source, Sequence):
        items = list(source)
    else:
        raise ValueError(f"scenario must be a path or a list of aircraft, got {type(source)}")
    if not items:
        raise ValueError("scenario holds no aircraft")
    table = np.zeros((len(items), len(SPAWN_FIELDS)))
    for k, item in enumerate(items):
        if not isinstance(item, Mapping):
            raise ValueError(f"scenario aircraft {k}: expected a mapping, got {type(item)}")
        unknown = set(item) - set(SPAWN_FIELDS)
        if unknown:
            raise ValueError(f"scenario aircraft {k}: unknown field(s) {sorted(unknown)}; "
                             f"valid: {list(SPAWN_FIELDS)}")
        for name in _REQUIRED:
            if name not in item or item[name] in (None, ""):
                raise ValueError(f"scenario aircraft {k}: missing field {name!r}")
        row = {"t_s": 0.0, "pair": k, **item}
        for col, name in enumerate(SPAWN_FIELDS):
            try:
                table[k, col] = float(row[name])
            except (TypeError, ValueError):
                raise ValueError(f"scenario aircraft {k}: field {name!r} is not a number: "
                                 f"{row[name]!r}") from None
            if not np.isfinite(table[k, col]):
                raise ValueError(f"scenario aircraft {k}: field {name!r} is not finite")
    checks = (("z_m", air.alt_min_m, air.alt_max_m),
              ("desired_alt_m", air.alt_min_m, air.alt_max_m),
              ("speed_mps", air.speed_min_mps, air.speed_max_mps),
              ("desired_speed_mps", air.speed_min_mps, air.speed_max_mps))
    for name, low, high in checks:
        col = table[:, SPAWN_FIELDS.index(name)]
        bad = np.flatnonzero((col < low) | (col > high))
        if bad.size:
            raise ValueError(f"scenario aircraft {int(bad[0])}: {name}={col[bad[0]]} outside "
                             f"[{low}, {high}]")
    r = np.hypot(table[:, 1], table[:, 2])
    bad = np.flatnonzero(r > air.radius_m)
    if bad.size:
        raise ValueError(f"scenario aircraft {int(bad[0])}: entry point outside the airspace "
                         f"(radius {air.radius_m} m)")
    table[:, 4] %= 360.0
    table[:, 8] %= 360.0
    order = np.argsort(table[:, 0], kind="stable")
    return SpawnQueue(table[order])


class ScenarioTraffic(TrafficMode):
    """``traffic.mode = "scenario"``: every episode replays ``traffic.scenario``
    (:func:`load_scenario`), each aircraft entering at its ``t_s``; ``step_limit`` truncates."""

    name = "scenario"
    # A fixed list replayed every episode is not a training distribution.
    trainable = False

    def __init__(self, traffic: TrafficConfig):
        super().__init__(traffic)
        self._table: np.ndarray | None = None

    def validate(self) -> None:
        """Raise ``ValueError`` when ``traffic.scenario`` is not given."""
        if self.traffic.scenario is None:
            raise ValueError("traffic.mode='scenario' needs traffic.scenario (a path or a list "
                             "of aircraft)")

    def prepare(self, air: AirspaceConfig) -> None:
        """Load and check the scenario (``ValueError`` naming the bad aircraft and field)."""
        self._aircraft(air)

    def _aircraft(self, air: AirspaceConfig) -> np.ndarray:
        """The scenario's spawn table ``[N, len(SPAWN_FIELDS)]``, loaded on first use only: a
        scenario file is read once per mode object, whatever later edits to it."""
        if self._table is None:
            self._table = load_scenario(self.traffic.scenario, air).table
        return self._table

    def max_aircraft(self, air: AirspaceConfig) -> int:
        """The number of scenario aircraft."""
        return self._aircraft(air).shape[0]

    def slot_capacity(self, air: AirspaceConfig) -> int:
        """The number of scenario aircraft (each takes one slot at most once), at least 2."""
        return max(2, self._aircraft(air).shape[0])

    def queue(self, rng: np.random.Generator, air: AirspaceConfig) -> SpawnQueue:
        """A fresh copy of the scenario's queue (``rng`` is not used)."""
        return SpawnQueue(self._aircraft(air).copy())
