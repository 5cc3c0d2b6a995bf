"""Write an evaluation day as a BlueSky scenario file (``.scn``, ``eval/export_bluesky.py``).

The traffic is the evaluation's own: :func:`day_traffic` builds the day's ``SimConfig`` with
:func:`~.protocol.day_config` (traffic preset, density, duration) and lets the simulation core
draw the queue exactly as :func:`~.protocol.fly` does (``BatchedAirspace.reset(seeds=[seed])``:
airspace 0 seeded with ``SeedSequence([seed, 0])``, ``marl_atc.sim.traffic.poisson_queue``).  No
draw is repeated here, so the exported aircraft are the ones the evaluation flies at that seed.

Entry times.  The queue holds continuous Poisson arrival times; the core places an aircraft at
the first decision step ``s`` with ``t_queue <= s·dt`` (+1e-9 s, the core's due test), at its
queued border position, and spawns nothing at the step limit.  :func:`day_traffic` applies the
same rule, so the ``CRE`` time of aircraft k is its ``entry_time_s`` in the evaluation's records
(a multiple of 5 s, at most one decision step after its queued arrival) and the file holds as
many aircraft as the evaluation day spawns.

Scenario syntax (BlueSky's ``HH:MM:SS.hh>COMMAND args`` lines, hours may exceed 23)::

    00:00:00.00>ASAS ON             conflict detection on (state-based)
    00:00:00.00>RESO OFF            no resolution ("none"); RESO MVP for "mvp"; ASAS OFF for "off"
    00:00:00.00>ZONER 5.399568      protected zone radius = C2 radius (10 km), nautical miles
    00:00:00.00>ZONEDH 1968.503937  half of its height = C2 half-height (600 m), feet
    00:00:00.00>DTLOOK 300.00       look-ahead time, s
    00:00:00.00>PAN <lat0>,<lon0>
    00:05:10.00>CRE AC00000,B744,<lat>,<lon>,<hdg>,<alt ft>,<CAS kts>
    00:05:10.00>ALT AC00000,<desired alt ft>      (targets=True: the flight plan, as "nominal")
    00:05:10.00>SPD AC00000,<desired CAS kts>
    00:05:10.00>HDG AC00000,<desired hdg>

Aircraft ``AC<k>`` is the evaluation's ``agent_id`` k (the k-th to enter).  BlueSky aircraft
are never deleted by the file: after leaving the sector they fly on (our core removes them at
exit), so a comparison of the two simulators counts BlueSky's events up to each aircraft's exit
from ours.

Deletion area (opt-in, ``delete_at_exit=True``, ``eval/export_bluesky.py --delete-area``): two
more header lines after ``DTLOOK``, ``POLY SECTOR,<lat,lon of 360 vertices>`` and ``AREA
SECTOR``, make BlueSky's AREA plugin delete each aircraft once it leaves the sector, as our core
does.  The polygon is the sector circle's circumscribed 360-gon in our projection (vertices at
``R / cos 0.5°``), so an aircraft is deleted at most 6 m beyond our exit radius and never before
it.  Why not ``CIRCLE SECTOR,<lat0>,<lon0>,<R nm>``: BlueSky 1.1.1 tests "inside a circle" with
``kwikdist(centre_lat, centre_lon, lat_array, lon_array)``, and its compiled ``kwikdist`` (the
default, ``prefer_compiled = True``) handles only a first point given as arrays or all four as
scalars: with scalar first arguments it converts the aircraft arrays with ``PyFloat_AsDouble``,
which numpy 2.x refuses for any array of one dimension (numpy 1.x accepted a one-element array,
so a single aircraft flew), and it returns with that error set, so BlueSky stopped at the
AREA plugin's first update with ``SystemError: <built-in function kwikdist> returned a result
with an exception set``.  A polygon is tested with matplotlib's ``Path.contains_points``, no
``kwikdist``, so the deletion area flies under BlueSky's default settings
(``tests/test_bluesky_export.py``, slow).  It stays opt-in so that the default file is unchanged.

Units and conventions (documented choices):

* Position: a flat-earth (equirectangular) projection around a reference point
  (:class:`GeoReference`, default 0° N 0° E): ``lat = lat0 + deg(y / R_E)``,
  ``lon = lon0 + deg(x / (R_E·cos lat0))`` with ``R_E`` = 6 371 000 m (BlueSky's ``Rearth``;
  ``x`` east, ``y`` north, metres from the airspace centre).  The inverse is exact up to the
  7 printed decimals (≈ 1 cm).  North stays north, so headings carry over unchanged (degrees
  clockwise from true north).  The east-west scale is exact on the reference latitude; at the
  default (the equator) it is within 0.03 % over the whole 150 km sector, which is why the
  equator is the default.
* Altitude: metres → feet (``1 ft = 0.3048 m``), printed with 2 decimals (BlueSky reads a plain
  number as feet; ``FLxxx`` would round to 100 ft).
* Speed: our speeds are true airspeeds; BlueSky's ``CRE`` and ``SPD`` take calibrated airspeed
  (CAS) in knots (or a Mach number).  Each TAS is converted to the CAS that gives that TAS in the
  ISA atmosphere (BlueSky's own ``vtas2cas`` formulas and constants) at the aircraft's altitude:
  the entry altitude for ``CRE``, the *desired* altitude for ``SPD``, so the aircraft holds its
  desired TAS once at its desired altitude.  BlueSky holds CAS (Mach above the crossover
  altitude) while climbing, so the TAS in transit differs from ours (we hold TAS).
* Dynamics are BlueSky's (performance model, bank angle, climb rate), not ours (1.5 °/s turns,
  ≤ 7.5° flight path); without targets (``targets=False``) every aircraft flies straight and
  level at its entry state, as under our ``noop`` policy, and the two simulators fly the same
  lines.  BlueSky does not model crashes: our crashed aircraft leave the sector, BlueSky's fly on.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marl_atc.atomic_io import atomic_write_text
from marl_atc.sim.config import CPA_LOOKAHEAD_S, SimConfig
from marl_atc.sim.core import BatchedAirspace
from marl_atc.sim.traffic import SPAWN_FIELDS

from .config import TRAFFIC_PRESETS
from .protocol import DAY_S, day_config

__all__ = ["ACID_DIGITS", "EARTH_RADIUS_M", "FT_M", "KNOWN_COMMANDS", "KT_MPS", "LINE_RE", "NM_M",
           "RESOLVERS", "SECTOR_POLY_VERTICES", "DayTraffic", "GeoReference", "aircraft_id",
           "day_traffic", "export_day", "format_time", "scenario_lines", "sector_polygon",
           "tas_to_cas", "write_scenario"]

FT_M = 0.3048                 # metres per foot
NM_M = 1852.0                 # metres per nautical mile
KT_MPS = NM_M / 3600.0        # m/s per knot
EARTH_RADIUS_M = 6_371_000.0  # BlueSky's Rearth

#: ``resolver`` choices → the ASAS commands of the header.
RESOLVERS = {
    "none": ("ASAS ON", "RESO OFF"),   # detect and count conflicts / LoS, resolve nothing
    "mvp": ("ASAS ON", "RESO MVP"),    # BlueSky's Modified Voltage Potential resolver
    "off": ("ASAS OFF", "RESO OFF"),   # no conflict detection at all
}
#: Every command a written file uses.
KNOWN_COMMANDS = ("ASAS", "RESO", "ZONER", "ZONEDH", "DTLOOK", "POLY", "AREA", "PAN", "CRE",
                  "ALT", "SPD", "HDG")
#: One scenario line: ``HH:MM:SS.hh>COMMAND args``.
LINE_RE = re.compile(r"^(\d{2,}):([0-5]\d):([0-5]\d\.\d{2})>([A-Z]+)(?: (\S.*))?$")
SECTOR_AREA = "SECTOR"
#: Vertices of the deletion area's polygon (the sector circle's circumscribed polygon).
SECTOR_POLY_VERTICES = 360
#: Digits of an aircraft id (``AC00042``; more when a day has more aircraft).
ACID_DIGITS = 5

_COL = {name: k for k, name in enumerate(SPAWN_FIELDS)}

# ISA (BlueSky's tools.aero constants): troposphere to 11 km, isothermal above.
_P0, _RHO0, _T0, _R_AIR, _T_STRAT = 101_325.0, 1.225, 288.15, 287.05287, 216.65


def _isa(h_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pressure [Pa] and density [kg/m³] of the ISA atmosphere at altitude ``h_m`` (BlueSky's
    ``vatmos``)."""
    h = np.asarray(h_m, dtype=float)
    t = np.maximum(_T0 - 0.0065 * h, _T_STRAT)
    rho = _RHO0 * (t / _T0) ** 4.256848030018761 * np.exp(-np.maximum(0.0, h - 11_000.0)
                                                          / 6341.552161)
    return rho * _R_AIR * t, rho


def tas_to_cas(tas_mps, h_m) -> np.ndarray:
    """Calibrated airspeed [m/s] of true airspeed ``tas_mps`` at altitude ``h_m`` (ISA; the
    formula of BlueSky's ``vtas2cas``, so BlueSky's ``vcas2tas`` gives the TAS back)."""
    tas = np.asarray(tas_mps, dtype=float)
    p, rho = _isa(h_m)
    qdyn = p * ((1.0 + rho * tas * tas / (7.0 * p)) ** 3.5 - 1.0)
    return np.sqrt(7.0 * _P0 / _RHO0 * ((qdyn / _P0 + 1.0) ** (2.0 / 7.0) - 1.0))


@dataclass(frozen=True)
class GeoReference:
    """Flat-earth (equirectangular) projection of our local frame (``x`` east, ``y`` north,
    metres from the airspace centre) around ``(lat_deg, lon_deg)``; see the module docstring."""

    lat_deg: float = 0.0
    lon_deg: float = 0.0
    earth_radius_m: float = EARTH_RADIUS_M

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat_deg) and abs(self.lat_deg) <= 80.0):
            raise ValueError(f"reference latitude must be within ±80°, got {self.lat_deg!r}")
        if not (math.isfinite(self.lon_deg) and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"reference longitude must be within ±180°, got {self.lon_deg!r}")
        if not (math.isfinite(self.earth_radius_m) and self.earth_radius_m > 0):
            raise ValueError(f"earth_radius_m must be positive, got {self.earth_radius_m!r}")

    @property
    def _east_radius_m(self) -> float:
        return self.earth_radius_m * math.cos(math.radians(self.lat_deg))

    def to_latlon(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """Local ``(x, y)`` metres → ``(lat, lon)`` degrees."""
        lat = self.lat_deg + np.degrees(np.asarray(y_m, dtype=float) / self.earth_radius_m)
        lon = self.lon_deg + np.degrees(np.asarray(x_m, dtype=float) / self._east_radius_m)
        return lat, lon

    def to_xy(self, lat_deg, lon_deg) -> tuple[np.ndarray, np.ndarray]:
        """``(lat, lon)`` degrees → local ``(x, y)`` metres (the inverse of :meth:`to_latlon`)."""
        y = np.radians(np.asarray(lat_deg, dtype=float) - self.lat_deg) * self.earth_radius_m
        x = np.radians(np.asarray(lon_deg, dtype=float) - self.lon_deg) * self._east_radius_m
        return x, y


@dataclass
class DayTraffic:
    """The aircraft an evaluation day spawns, in entry order.

    ``table``: the core's spawn rows (``SPAWN_FIELDS`` columns, ``t_s`` = queued arrival) of
    the aircraft that enter before the step limit; ``entry_step`` / ``entry_time_s``: the
    decision step and time at which the core places each; ``agent_id``: 0, 1, ... (entry order).
    """

    config: SimConfig
    seed: int
    table: np.ndarray
    entry_step: np.ndarray
    entry_time_s: np.ndarray

    @property
    def agent_id(self) -> np.ndarray:
        return np.arange(self.table.shape[0])

    def column(self, name: str) -> np.ndarray:
        """One ``SPAWN_FIELDS`` column of ``table``."""
        return self.table[:, _COL[name]]


def day_traffic(density: float = 1.0, seed: int = 0, traffic_preset: str = "spec",
                duration_s: float = DAY_S, base: SimConfig | None = None) -> DayTraffic:
    """The aircraft of the evaluation day (``day_config(density, duration_s)`` with the preset's
    pairs per day) at ``seed``, drawn by the core as :func:`~.protocol.fly` draws them."""
    if traffic_preset not in TRAFFIC_PRESETS:
        raise ValueError(f"traffic_preset must be one of {sorted(TRAFFIC_PRESETS)}, got "
                         f"{traffic_preset!r}")
    if not (math.isfinite(density) and density > 0):
        raise ValueError(f"density must be a positive number, got {density!r}")
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    cfg = day_config(density, duration_s, base=base,
                     pairs_per_day_at_1x=TRAFFIC_PRESETS[traffic_preset])
    sim = BatchedAirspace(cfg, 1)
    sim.reset(seeds=[int(seed)])       # the evaluation's seeding and queue draw
    table = sim.queues[0].table.copy()
    dt = cfg.airspace.decision_dt_s
    # The core's due test: aircraft k enters at the first step s with t_k <= s·dt + 1e-9 (same
    # floats: an int64 step count times dt), never at the step limit.
    n_max = cfg.step_limit
    due_at = np.arange(n_max + 1, dtype=np.int64) * dt + 1e-9
    step = np.searchsorted(due_at, table[:, _COL["t_s"]], side="left")
    keep = step < n_max
    step = step[keep]
    return DayTraffic(config=cfg, seed=int(seed), table=table[keep], entry_step=step,
                      entry_time_s=step * dt)


def aircraft_id(agent_id: int, width: int = ACID_DIGITS) -> str:
    """BlueSky's id of our aircraft ``agent_id``: ``AC`` and the id, zero-padded to ``width``
    digits (``AC00042``)."""
    return f"AC{int(agent_id):0{width}d}"


def format_time(t_s: float) -> str:
    """``HH:MM:SS.hh`` (hours not wrapped at 24)."""
    centi = int(round(float(t_s) * 100.0))
    if centi < 0:
        raise ValueError(f"scenario times must be >= 0, got {t_s!r}")
    h, rem = divmod(centi, 360_000)
    m, rem = divmod(rem, 6000)
    s, c = divmod(rem, 100)
    return f"{h:02d}:{m:02d}:{s:02d}.{c:02d}"


def _num(value: float, digits: int) -> str:
    text = f"{float(value):.{digits}f}"
    return "0." + "0" * digits if text == "-0." + "0" * digits else text


def sector_polygon(radius_m: float, ref: GeoReference,
                   n_vertices: int = SECTOR_POLY_VERTICES) -> tuple[np.ndarray, np.ndarray]:
    """``(lat, lon)`` degrees ``[n_vertices]`` of the polygon circumscribing the sector circle
    of ``radius_m`` around ``ref`` in its projection: vertices at ``radius_m / cos(π / n)``,
    the first due north, clockwise, so every point of the circle lies inside it."""
    if n_vertices < 3:
        raise ValueError(f"a polygon needs at least 3 vertices, got {n_vertices}")
    bearing = np.radians(np.arange(n_vertices) * 360.0 / n_vertices)
    r = radius_m / math.cos(math.pi / n_vertices)
    return ref.to_latlon(r * np.sin(bearing), r * np.cos(bearing))


def scenario_lines(day: DayTraffic, resolver: str = "none", targets: bool = True,
                   ref: GeoReference | None = None, actype: str = "B744",
                   dtlook_s: float = CPA_LOOKAHEAD_S, delete_at_exit: bool = False) -> list[str]:
    """The scenario's lines (no newlines): header at 00:00:00.00, then per aircraft, at its
    entry time, ``CRE`` followed (``targets``) by ``ALT``/``SPD``/``HDG`` to its desired
    state.  ``delete_at_exit`` adds the sector deletion area (module docstring: a polygon, as
    BlueSky 1.1.1's compiled geo functions fail on a ``CIRCLE`` area under numpy 2.x)."""
    if resolver not in RESOLVERS:
        raise ValueError(f"resolver must be one of {sorted(RESOLVERS)}, got {resolver!r}")
    if not re.fullmatch(r"[A-Z0-9]{2,8}", actype):
        raise ValueError(f"actype must be a BlueSky aircraft type code (2-8 upper-case letters "
                         f"or digits), got {actype!r}")
    if not (math.isfinite(dtlook_s) and dtlook_s > 0):
        raise ValueError(f"dtlook_s must be positive, got {dtlook_s!r}")
    ref = ref if ref is not None else GeoReference()
    air = day.config.airspace
    t0 = format_time(0.0)
    lat0, lon0 = _num(ref.lat_deg, 7), _num(ref.lon_deg, 7)
    header = [*RESOLVERS[resolver],
              f"ZONER {_num(air.c2_radius_m / NM_M, 6)}",
              f"ZONEDH {_num(air.c2_half_height_m / FT_M, 6)}",
              f"DTLOOK {_num(dtlook_s, 2)}"]
    if delete_at_exit:
        lat_v, lon_v = sector_polygon(air.radius_m, ref)
        coords = ",".join(f"{_num(a, 7)},{_num(o, 7)}" for a, o in zip(lat_v, lon_v, strict=True))
        header += [f"POLY {SECTOR_AREA},{coords}", f"AREA {SECTOR_AREA}"]
    header.append(f"PAN {lat0},{lon0}")
    lines = [f"{t0}>{cmd}" for cmd in header]

    lat, lon = ref.to_latlon(day.column("x_m"), day.column("y_m"))
    z = day.column("z_m")
    cas_kt = tas_to_cas(day.column("speed_mps"), z) / KT_MPS
    z_d = day.column("desired_alt_m")
    cas_d_kt = tas_to_cas(day.column("desired_speed_mps"), z_d) / KT_MPS
    width = max(ACID_DIGITS, len(str(max(day.table.shape[0] - 1, 0))))
    hdg, hdg_d = day.column("heading_deg"), day.column("desired_heading_deg")
    for k in range(day.table.shape[0]):
        t = format_time(day.entry_time_s[k])
        acid = aircraft_id(k, width)
        lines.append(f"{t}>CRE {acid},{actype},{_num(lat[k], 7)},{_num(lon[k], 7)},"
                     f"{_num(hdg[k], 2)},{_num(z[k] / FT_M, 2)},{_num(cas_kt[k], 2)}")
        if targets:
            lines += [f"{t}>ALT {acid},{_num(z_d[k] / FT_M, 2)}",
                      f"{t}>SPD {acid},{_num(cas_d_kt[k], 2)}",
                      f"{t}>HDG {acid},{_num(hdg_d[k], 2)}"]
    return lines


def write_scenario(path: str | os.PathLike, lines: list[str]) -> Path:
    """Write ``lines`` to ``path`` atomically (temporary file in the same directory, fsync,
    ``os.replace``): an interrupted export leaves no partial ``.scn``."""
    return atomic_write_text(path, "\n".join(lines) + "\n")


def export_day(path: str | os.PathLike, density: float = 1.0, seed: int = 0,
               traffic_preset: str = "spec", duration_s: float = DAY_S, resolver: str = "none",
               targets: bool = True, ref: GeoReference | None = None, actype: str = "B744",
               dtlook_s: float = CPA_LOOKAHEAD_S, delete_at_exit: bool = False,
               base: SimConfig | None = None) -> DayTraffic:
    """Write the evaluation day (``traffic_preset``, ``density``, ``seed``, ``duration_s``) as a
    BlueSky scenario to ``path``; returns the exported :class:`DayTraffic`."""
    day = day_traffic(density, seed, traffic_preset, duration_s, base)
    write_scenario(path, scenario_lines(day, resolver=resolver, targets=targets, ref=ref,
                                        actype=actype, dtlook_s=dtlook_s,
                                        delete_at_exit=delete_at_exit))
    return day
