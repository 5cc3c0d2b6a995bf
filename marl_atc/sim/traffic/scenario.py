"""Scenario traffic (docs/model.md §4): a user-given list of aircraft with entry time, state and
desired state.

A scenario replays an encounter exactly.  Each aircraft is a mapping with the keys

``t_s`` (entry time, s; default 0), ``x_m``, ``y_m``, ``z_m``, ``heading_deg``, ``speed_mps``,
``desired_alt_m``, ``desired_speed_mps``, ``desired_heading_deg`` and optionally ``pair`` (an
integer id grouping aircraft for the pair metrics; default: its own index).

Sources: a Python list of such mappings, a YAML file holding that list (or ``{aircraft: [...]}``),
or a CSV file with those column names.  Entry positions may lie anywhere inside the airspace.

**One scenario per airspace.**  ``TrafficConfig.scenario`` may instead be a list of sources, one
per airspace (``[source_0, source_1, ...]``, each a path or a list of aircraft mappings): airspace
b of a simulator then replays ``source_b``, and the list's length must equal the simulator's
number of airspaces (``ValueError`` at its first reset otherwise).  A list is read as one
scenario when its items are mappings (aircraft) and as per-airspace scenarios when none is
(:func:`scenario_sources`).  Every airspace flies its scenario exactly as a one-airspace
simulator of that scenario alone would.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..settings import AirspaceConfig, TrafficConfig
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


def scenario_sources(source: Any) -> list[Any] | None:
    """The per-airspace sources of a ``TrafficConfig.scenario`` value (a list of paths or
    aircraft lists, one per airspace), or None when it is one scenario (a path, or a list of
    aircraft mappings; an empty list counts as one scenario holding no aircraft).

    Raises ``ValueError`` for a list mixing aircraft mappings with other items.
    """
    if isinstance(source, (str, Path)) or not isinstance(source, Sequence) or not source:
        return None
    is_aircraft = [isinstance(item, Mapping) for item in source]
    if all(is_aircraft):
        return None
    if any(is_aircraft):
        k = is_aircraft.index(not is_aircraft[0])
        raise ValueError("traffic.scenario mixes aircraft mappings with other items (item "
                         f"{k}: {type(source[k]).__name__}); give one scenario (a list of "
                         "aircraft mappings) or one scenario per airspace (a list of paths or "
                         "aircraft lists)")
    return list(source)


class ScenarioTraffic(TrafficMode):
    """``traffic.mode = "scenario"``: every episode replays ``traffic.scenario``
    (:func:`load_scenario`), each aircraft entering at its ``t_s``; ``step_limit`` truncates.

    With one scenario per airspace (:func:`scenario_sources`), airspace b replays the b-th;
    capacities are the largest scenario's.
    """

    name = "scenario"
    # A fixed list replayed every episode is not a training distribution.
    trainable = False

    def __init__(self, traffic: TrafficConfig):
        super().__init__(traffic)
        self._tables: list[np.ndarray] | None = None
        self._per_airspace = False

    def validate(self) -> None:
        """Raise ``ValueError`` when ``traffic.scenario`` is not given, or is a list mixing
        aircraft with per-airspace sources."""
        if self.traffic.scenario is None:
            raise ValueError("traffic.mode='scenario' needs traffic.scenario (a path or a list "
                             "of aircraft, or a list of those, one per airspace)")
        scenario_sources(self.traffic.scenario)

    def prepare(self, air: AirspaceConfig) -> None:
        """Load and check the scenario(s) (``ValueError`` naming the bad aircraft and field,
        and the airspace for per-airspace scenarios)."""
        self._loaded(air)

    def _loaded(self, air: AirspaceConfig) -> list[np.ndarray]:
        """The spawn tables ``[N_b, len(SPAWN_FIELDS)]``: one per airspace, or the one of a
        single scenario; loaded on first use only, so a scenario file is read once per mode
        object, whatever later edits to it."""
        if self._tables is None:
            sources = scenario_sources(self.traffic.scenario)
            if sources is None:
                self._tables = [load_scenario(self.traffic.scenario, air).table]
            else:
                tables = []
                for b, src in enumerate(sources):
                    try:
                        tables.append(load_scenario(src, air).table)
                    except ValueError as err:
                        raise ValueError(f"traffic.scenario[{b}] (airspace {b}): {err}") from None
                self._tables = tables
            self._per_airspace = sources is not None
        return self._tables

    def max_aircraft(self, air: AirspaceConfig) -> int:
        """The number of scenario aircraft (of the largest per-airspace scenario)."""
        return max(t.shape[0] for t in self._loaded(air))

    def slot_capacity(self, air: AirspaceConfig) -> int:
        """The number of scenario aircraft (each takes one slot at most once; of the largest
        per-airspace scenario), at least 2."""
        return max(2, self.max_aircraft(air))

    def queue(self, rng: np.random.Generator, air: AirspaceConfig) -> SpawnQueue:
        """A fresh copy of the scenario's queue (``rng`` is not used).  ``ValueError`` for
        per-airspace scenarios, whose queue depends on the airspace (:meth:`airspace_queue`)."""
        tables = self._loaded(air)
        if self._per_airspace:
            raise ValueError(f"traffic.scenario holds one scenario per airspace ({len(tables)}): "
                             "ask airspace_queue(rng, air, airspace, n_airspaces)")
        return SpawnQueue(tables[0].copy())

    def airspace_queue(self, rng: np.random.Generator, air: AirspaceConfig, airspace: int,
                       n_airspaces: int) -> SpawnQueue:
        """A fresh copy of airspace ``airspace``'s scenario queue (``rng`` is not used); for a
        single scenario, :meth:`queue`.  ``ValueError`` when per-airspace scenarios do not
        number ``n_airspaces``."""
        tables = self._loaded(air)
        if not self._per_airspace:
            return self.queue(rng, air)
        if len(tables) != n_airspaces:
            raise ValueError(f"traffic.scenario holds {len(tables)} scenarios, one per "
                             f"airspace, but the simulator has {n_airspaces} airspaces")
        return SpawnQueue(tables[airspace].copy())
