"""BlueSky in the loop (``eval/bluesky_fly.py``): any policy flown inside the BlueSky simulator.

The evaluation's own simulation core runs as a *mirror* of BlueSky: :func:`fly_in_bluesky` is
:func:`~.protocol.fly` with every decision step flown by :class:`BlueSkyFlight` (the core's
external-flight hook, :mod:`marl_atc.sim.external`).  So every policy acts unchanged on a
:class:`~marl_atc.sim.core.BatchedAirspace` (``policy.act(sim)``), and the traffic, the
records, the metrics and the conflict log are the evaluation's, counted from BlueSky's
positions.  One decision step (5 s):

1. **Traffic.**  BlueSky's aircraft are made the ones the mirror flies: an aircraft the mirror
   spawned (from the day's seeded queue, at its entry step, exactly as the evaluation) is
   created in BlueSky (``traf.cre``) at its entry position, heading, altitude and speed; one
   that left the mirror (beyond the 150 km circle at a step's end, or crashed) is deleted.
2. **Commands.**  The policy's actions move each aircraft's heading, altitude and speed
   commands one grid step (``dynamics.apply_valid_actions``, the core's numbers); they go to
   BlueSky's autopilot through its traffic API (``ap.selhdgcmd``, ``ap.selaltcmd``,
   ``ap.selspdcmd``, the functions behind the ``HDG``/``ALT``/``SPD`` commands).  Our speeds are
   true airspeeds and BlueSky's speed command is a calibrated airspeed: the TAS command is sent
   every step as the CAS giving it at the aircraft's current altitude (ISA,
   :func:`~.bluesky_export.tas_to_cas`), so the TAS is held through climbs as in our model.
   The speed command is kept here (BlueSky's TAS lags it: the mirror's ``speed_mps`` is the
   flown TAS); heading and altitude commands are the mirror's ``heading_cmd_deg`` /
   ``alt_cmd_m``.
3. **Flight.**  BlueSky steps ``decision_dt_s / sim_dt_s`` times with its own performance model
   (OpenAP by default: bank-angle turns, climb rates, acceleration); the positions after every
   BlueSky step make the track on which :func:`~.track_crashes.track_crashes` finds crashes.
4. **State.**  BlueSky's latitude, longitude, altitude, heading, TAS and vertical speed at the
   step's end go back into the mirror (``GeoReference.to_xy``: the export's projection), which
   then does the rest of its step: exits, spawns, C1/C2 geometry, losses of separation and the
   uncontrollable rule, the records.

BlueSky runs in this process (``bs.init(mode="sim", detached=True)`` once per process, reset
per day), with its default settings file copied into a work directory of its own (a temporary
one unless given, removed when the process exits) so that nothing of a user's ``~/bluesky``
is read or written; its conflict
detection is switched off (the mirror counts the conflicts).  One airspace per run.
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
from importlib import resources
from pathlib import Path

import numpy as np

from marl_atc.sim.config import SimConfig
from marl_atc.sim.core import BatchedAirspace
from marl_atc.sim.crashes import Crashes
from marl_atc.sim.dynamics import apply_valid_actions
from marl_atc.sim.external import FlownStep

from .bluesky_export import GeoReference, aircraft_id, tas_to_cas
from .metrics import RunRecord
from .protocol import fly
from .track_crashes import track_crashes

__all__ = ["BLUESKY_REQUIREMENT", "COMPARE_METRICS", "SIMULATORS", "BlueSkyFlight",
           "bluesky_version", "comparison_columns", "comparison_markdown", "comparison_rows",
           "fly_in_bluesky"]

#: The tested BlueSky release (the ``bluesky`` extra of pyproject.toml).
BLUESKY_REQUIREMENT = "bluesky-simulator==1.1.1"
#: The process's BlueSky: ``(module, work directory, sim_dt_s)`` once initialised.
_BLUESKY: dict[str, object] = {}


def bluesky_version() -> str | None:
    """The installed ``bluesky-simulator`` version, None when it is not installed."""
    from importlib import metadata

    try:
        return metadata.version("bluesky-simulator")
    except metadata.PackageNotFoundError:
        return None


def _bluesky(sim_dt_s: float, workdir: str | Path | None):
    """Import and initialise BlueSky once per process (``bs.init`` cannot run twice); later
    calls must ask for the same time step."""
    if _BLUESKY:
        if _BLUESKY["sim_dt_s"] != sim_dt_s:
            raise ValueError(f"BlueSky runs with sim_dt_s={_BLUESKY['sim_dt_s']} in this "
                             f"process; got {sim_dt_s}")
        return _BLUESKY["bs"]
    try:
        import bluesky as bs
    except ImportError as err:
        raise ImportError(f"BlueSky in the loop needs {BLUESKY_REQUIREMENT}: pip install -e "
                          "'.[bluesky]'") from err
    if workdir is not None:
        work = Path(workdir)
    else:
        # BlueSky writes ~16 MB of caches and logs there: a temporary work directory is
        # removed when the process ends, so repeated runs leave nothing behind.
        work = Path(tempfile.mkdtemp(prefix="bluesky_"))
        atexit.register(shutil.rmtree, work, ignore_errors=True)
    work.mkdir(parents=True, exist_ok=True)
    # BlueSky's own defaults (its performance model, compiled geo functions), with our time
    # step, in a settings file of the work directory: ~/bluesky is never touched.
    cfg = resources.files("bluesky").joinpath("resources/default.cfg").read_text()
    (work / "settings.cfg").write_text(cfg + f"\nsimdt = {sim_dt_s!r}\n")
    bs.init(mode="sim", detached=True, workdir=str(work), configfile=str(work / "settings.cfg"))
    _BLUESKY.update(bs=bs, workdir=work, sim_dt_s=sim_dt_s)
    return bs


class BlueSkyFlight:
    """Flies the decision steps of airspace 0 of a mirror in BlueSky (an
    :class:`~marl_atc.sim.external.ExternalFlight`; module docstring).

    ``sim_dt_s``: BlueSky's time step (its ``simdt``), a divisor of the 5 s decision step;
    ``actype``: the BlueSky aircraft type of every aircraft; ``ref``: the projection (the
    export's, default 0° N 0° E); ``workdir``: BlueSky's work directory (default: temporary).
    Call :meth:`reset` before each day.
    """

    def __init__(self, ref: GeoReference | None = None, sim_dt_s: float = 0.5,
                 actype: str = "B744", workdir: str | Path | None = None):
        if not (np.isfinite(sim_dt_s) and sim_dt_s > 0):
            raise ValueError(f"sim_dt_s must be positive, got {sim_dt_s!r}")
        self.ref = ref if ref is not None else GeoReference()
        self.sim_dt_s = float(sim_dt_s)
        self.actype = actype
        self.bs = _bluesky(self.sim_dt_s, workdir)
        # speed command (TAS, m/s) per agent id; NaN: not in BlueSky
        self._speed_cmd_mps = np.zeros(0)

    def reset(self) -> None:
        """Empty BlueSky for a new day: simulation reset (clock 0, no traffic), conflict
        detection off, running."""
        bs = self.bs
        bs.sim.reset()
        bs.stack.stack("ASAS OFF")
        bs.sim.op()
        self._speed_cmd_mps = np.zeros(0)

    # ------------------------------------------------------------------ per step
    def sub_steps(self, dt_s: float) -> int:
        """BlueSky steps per decision step of ``dt_s``; ``ValueError`` unless ``sim_dt_s``
        divides it."""
        n = int(round(dt_s / self.sim_dt_s))
        if n < 1 or abs(n * self.sim_dt_s - dt_s) > 1e-9:
            raise ValueError(f"sim_dt_s={self.sim_dt_s} must divide the decision step {dt_s}")
        return n

    def _sync_traffic(self, sim: BatchedAirspace, slots: np.ndarray) -> np.ndarray:
        """Make BlueSky's aircraft those of the mirror's ``slots`` of airspace 0 (delete the
        others, create the new ones at their mirror state); returns their BlueSky indices."""
        traf = self.bs.traf
        ids = sim.agent_id[0, slots]
        have = np.array([int(a[2:]) for a in traf.id], np.int64)
        gone = ~np.isin(have, ids)
        if gone.any():
            traf.delete(np.flatnonzero(gone))
            self._speed_cmd_mps[have[gone]] = np.nan
        new = ~np.isin(ids, have)
        if new.any():
            s = slots[new]
            z = sim.z_m[0, s]
            lat, lon = self.ref.to_latlon(sim.x_m[0, s], sim.y_m[0, s])
            traf.cre([aircraft_id(k) for k in ids[new]], self.actype, lat, lon,
                     sim.heading_deg[0, s].copy(), z.copy(), tas_to_cas(sim.speed_mps[0, s], z))
            top = int(ids.max()) + 1
            if top > self._speed_cmd_mps.size:
                self._speed_cmd_mps = np.concatenate(
                    [self._speed_cmd_mps, np.full(top - self._speed_cmd_mps.size, np.nan)])
            self._speed_cmd_mps[ids[new]] = sim.speed_mps[0, s]
        index = {a: k for k, a in enumerate(traf.id)}
        return np.array([index[aircraft_id(k)] for k in ids], np.int64)

    def _xyz(self, idx: np.ndarray) -> np.ndarray:
        """``[N, 3]`` local ``(x, y, z)`` metres of BlueSky aircraft ``idx``."""
        traf = self.bs.traf
        x, y = self.ref.to_xy(traf.lat[idx], traf.lon[idx])
        return np.stack([x, y, traf.alt[idx]], axis=-1)

    def fly(self, sim: BatchedAirspace, actions: np.ndarray, acting: np.ndarray) -> FlownStep:
        """One decision step of airspace 0 in BlueSky (module docstring, steps 1–4)."""
        if sim.n_airspaces != 1:
            raise ValueError(f"BlueSky flies one airspace at a time, got {sim.n_airspaces}")
        bs, air = self.bs, sim.config.airspace
        dt = air.decision_dt_s
        n_sub = self.sub_steps(dt)
        t_ours = float(sim.step_count[0]) * dt
        if abs(bs.sim.simt - t_ours) > 1e-6:
            raise RuntimeError(f"BlueSky's clock ({bs.sim.simt} s) is not the mirror's "
                               f"({t_ours} s): call reset() before each day")
        slots = np.flatnonzero(acting[0])
        idx = self._sync_traffic(sim, slots)
        ids = sim.agent_id[0, slots]
        alt, spd, hdg = apply_valid_actions(actions[0, slots], sim.alt_cmd_m[0, slots],
                                            self._speed_cmd_mps[ids],
                                            sim.heading_cmd_deg[0, slots], air)
        self._speed_cmd_mps[ids] = spd
        traf = bs.traf
        if slots.size:
            traf.ap.selaltcmd(idx, alt)
            traf.ap.selhdgcmd(idx, hdg)
            traf.ap.selspdcmd(idx, tas_to_cas(spd, traf.alt[idx]))
        track = np.empty((n_sub + 1, slots.size, 3))
        track[0] = self._xyz(idx)
        for k in range(n_sub):
            bs.sim.step()
            track[k + 1] = self._xyz(idx)
        shape = acting.shape
        out = {name: np.zeros(shape) for name in ("x_m", "y_m", "z_m", "heading_deg",
                                                   "speed_mps", "vz_mps")}
        for name, value in (("x_m", track[-1, :, 0]), ("y_m", track[-1, :, 1]),
                            ("z_m", track[-1, :, 2]), ("heading_deg", traf.hdg[idx]),
                            ("speed_mps", traf.tas[idx]), ("vz_mps", traf.vs[idx])):
            out[name][0, slots] = value
        i, j = track_crashes(track, air.crash_distance_m)
        hits = None
        if i.size:
            crashed = np.zeros(shape, bool)
            crashed[0, slots[i]] = True
            crashed[0, slots[j]] = True
            hits = Crashes(crashed, np.zeros(i.size, np.int64), slots[i], slots[j])
        return FlownStep(**out, crashes=hits)


def fly_in_bluesky(policy, config: SimConfig, seed: int, flight: BlueSkyFlight,
                   progress=None) -> RunRecord:
    """One evaluation day (``config``, ``seed``) flown by ``policy`` in BlueSky: the
    :class:`~.metrics.RunRecord` of the mirror (:func:`~.protocol.fly` with ``flight``), nominal
    crossing times included (ours: the alone-flight of our model)."""
    flight.reset()
    return fly(policy, config, [int(seed)], progress=progress, flight=flight)[0]


# ---------------------------------------------------------------------------- sim-to-sim table
#: The metrics of the sim-to-sim table, in its column order (names of the metric registry).
COMPARE_METRICS = ("conflicts_solved_pct", "los_per_hour", "crashes", "correct_exit_pct",
                   "avg_extra_maneuvers", "avg_delay_s")
#: The simulator column of the table.
SIMULATORS = ("ours", "BlueSky")


def comparison_rows(ours: list[dict], bluesky: list[dict]) -> list[dict]:
    """One row per (method, simulator) of the runs of both (``runs.csv`` rows, ``ours`` read
    back with ``merge.read_runs``): the mean of each :data:`COMPARE_METRICS` over the seeds
    both flew, and the per-seed values (``<metric>_seeds``, ``;``-separated, seed order).
    Methods and seeds are those of ``bluesky``; a method or seed missing from ``ours``
    raises ``ValueError``."""
    def by_key(rows):
        return {(r["method"], float(r["density"]), int(r["seed"])): r for r in rows}

    mine, theirs = by_key(ours), by_key(bluesky)
    missing = sorted(set(theirs) - set(mine))
    if missing:
        raise ValueError(f"runs flown in BlueSky but not in ours: {missing}")
    out = []
    cells = dict.fromkeys((m, d) for m, d, _ in theirs)
    for method, density in cells:
        seeds = sorted(s for m, d, s in theirs if (m, d) == (method, density))
        for simulator, rows in zip(SIMULATORS, (mine, theirs), strict=True):
            row = {"method": method, "density": density, "simulator": simulator,
                   "seeds": ";".join(str(s) for s in seeds),
                   "duration_s": float(rows[(method, density, seeds[0])]["duration_s"])}
            for m in COMPARE_METRICS:
                values = [float(rows[(method, density, s)][m]) for s in seeds]
                row[m] = float(np.mean(values))
                row[f"{m}_seeds"] = ";".join(f"{v:.4g}" for v in values)
            out.append(row)
    return out


def comparison_columns() -> list[str]:
    """The columns of ``comparison.csv``."""
    return ["method", "density", "simulator", "seeds", "duration_s", *COMPARE_METRICS,
            *(f"{m}_seeds" for m in COMPARE_METRICS)]


def comparison_markdown(rows: list[dict], meta: dict) -> str:
    """The sim-to-sim table as markdown: one line per (method, simulator), the seed mean of
    each metric with the per-seed values beneath it; ``meta``: lines of settings above it."""
    from .metrics import METRICS

    lines = ["# Sim-to-sim: our simulator vs BlueSky in the loop", ""]
    lines += [f"- {k}: {v}" for k, v in meta.items()]
    lines += ["", "Mean over the seeds (per-seed values in brackets, seed order).", "",
              "| method | simulator | " + " | ".join(METRICS[m].header for m in COMPARE_METRICS)
              + " |", "|---|---|" + "---|" * len(COMPARE_METRICS)]
    for r in rows:
        cells = [f"{r[m]:.{METRICS[m].digits}f} ({r[f'{m}_seeds'].replace(';', ', ')})"
                 for m in COMPARE_METRICS]
        lines.append(f"| {r['method']} | {r['simulator']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
