"""Fly a BlueSky scenario file headless, with the MARLATC plugin available, and report the
separation.

    python -m marl_atc.bluesky_plugin.headless my.scn --duration-s 600 --json out.json

BlueSky runs in this process, detached (no GUI, no network), in a work directory of its own
(``--workdir``, default a temporary one) with its default settings plus ``simdt``
(:func:`marl_atc.evaluation.bluesky_loop._bluesky`), so a user's ``~/bluesky`` is never read or
written; the plugin file is copied into that directory's ``plugins`` folder, so the scenario's
``PLUGIN LOAD MARLATC`` finds it.  After every BlueSky step the pair geometry of all aircraft is
measured with the project's C2 volume (10 km / ±600 m).  The report (JSON):

* ``min_sep_norm``: the smallest ``max(d_h / R_C2, |dz| / H_C2)`` over pairs and steps (< 1:
  a loss of separation), and ``min_hdist_m``, the smallest horizontal distance;
* ``pairs``: per pair (``"ID1 ID2"``, sorted) its smallest ``min_sep_norm`` and ``min_hdist_m``;
* ``los_pairs``: the pairs that lost separation at some step (``[id, id]``), and
  ``los_pair_s``: the pair-seconds spent in a loss;
* ``final``: per aircraft at the end, its heading, altitude, TAS and whether a resolution
  holds it (``cr.active``);
* ``echo``: BlueSky's stack echo (command replies and errors), ``simt_s``, ``aircraft``.

One BlueSky per process (``bs.init`` runs once), so call it in a fresh process.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from marl_atc.evaluation.bluesky_export import EARTH_RADIUS_M
from marl_atc.sim.config import AirspaceConfig

from . import install

__all__ = ["fly_scenario", "pair_separation"]


def pair_separation(lat_deg, lon_deg, alt_m, air: AirspaceConfig | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Upper-triangle pair geometry of ``N`` aircraft: ``(i, j, hdist_m, sep_norm)`` as
    ``(i, j)`` index arrays ``[P]`` with ``hdist_m [P]`` (flat-earth around each pair's mean
    latitude, R = 6 371 km) and ``sep_norm [P]`` = ``max(d_h / R_C2, |dz| / H_C2)``."""
    air = air if air is not None else AirspaceConfig()
    lat, lon, z = (np.asarray(a, float) for a in (lat_deg, lon_deg, alt_m))
    i, j = np.triu_indices(lat.size, 1)
    mid = np.radians(0.5 * (lat[i] + lat[j]))
    dlon = (lon[j] - lon[i] + 180.0) % 360.0 - 180.0
    dx = np.radians(dlon) * np.cos(mid) * EARTH_RADIUS_M
    dy = np.radians(lat[j] - lat[i]) * EARTH_RADIUS_M
    hdist = np.hypot(dx, dy)
    sep = np.maximum(hdist / air.c2_radius_m, np.abs(z[j] - z[i]) / air.c2_half_height_m)
    return np.stack([i, j]), hdist, sep


def fly_scenario(scenario: str | Path, duration_s: float, sim_dt_s: float = 0.5,
                 workdir: str | Path | None = None) -> dict:
    """Fly ``scenario`` for ``duration_s`` of BlueSky time at ``sim_dt_s`` (module docstring);
    returns the report."""
    from marl_atc.evaluation.bluesky_loop import _bluesky

    if workdir is None:
        import atexit
        import shutil
        import tempfile

        workdir = Path(tempfile.mkdtemp(prefix="bluesky_plugin_"))
        atexit.register(shutil.rmtree, workdir, ignore_errors=True)
    work = Path(workdir)
    install(work / "plugins")            # before bs.init, which lists the plugins
    bs = _bluesky(float(sim_dt_s), work)
    echoes: list[str] = []
    send = bs.net.send

    def record(topic, data="", to_group=b""):
        # detached BlueSky sends its stack echo nowhere: keep it for the report
        if topic == "ECHO" and isinstance(data, dict):
            echoes.append(str(data.get("text", "")))
        return send(topic, data, to_group)

    bs.net.send = record
    bs.stack.stack(f"IC {Path(scenario).resolve()}")
    air = AirspaceConfig()
    min_sep, min_h, los, los_s, seen = np.inf, np.inf, set(), 0.0, set()
    pairs: dict[str, dict[str, float]] = {}
    while bs.sim.simt < duration_s - 1e-9:
        bs.sim.step()
        traf = bs.traf
        seen.update(traf.id)
        if traf.ntraf < 2:
            continue
        (i, j), hdist, sep = pair_separation(traf.lat, traf.lon, traf.alt, air)
        min_sep, min_h = min(min_sep, float(sep.min())), min(min_h, float(hdist.min()))
        lost = sep < 1.0
        los_s += float(np.count_nonzero(lost)) * bs.sim.simdt
        ids = traf.id
        for a, b, h, n in zip(i, j, hdist, sep, strict=True):
            key = " ".join(sorted((ids[a], ids[b])))
            best = pairs.setdefault(key, {"min_sep_norm": np.inf, "min_hdist_m": np.inf})
            best["min_sep_norm"] = min(best["min_sep_norm"], float(n))
            best["min_hdist_m"] = min(best["min_hdist_m"], float(h))
        los.update(tuple(sorted((ids[a], ids[b]))) for a, b in zip(i[lost], j[lost], strict=True))
    traf = bs.traf
    final = {a: {"hdg_deg": float(traf.hdg[k]), "alt_m": float(traf.alt[k]),
                 "tas_mps": float(traf.tas[k]), "held": bool(traf.cr.active[k])}
             for k, a in enumerate(traf.id)}
    return {"scenario": str(scenario), "simt_s": float(bs.sim.simt), "sim_dt_s": float(sim_dt_s),
            "aircraft": sorted(seen), "min_sep_norm": min_sep, "min_hdist_m": min_h, "pairs": pairs,
            "los_pairs": sorted(list(p) for p in los), "los_pair_s": los_s, "final": final,
            "echo": echoes}


def main(argv: list[str] | None = None) -> int:
    """Fly the scenario and print (or write, ``--json``) the report."""
    p = argparse.ArgumentParser(prog="python -m marl_atc.bluesky_plugin.headless",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("scenario", help="BlueSky scenario file (.scn)")
    p.add_argument("--duration-s", type=float, default=600.0,
                   help="simulated seconds to fly (default 600)")
    p.add_argument("--sim-dt", type=float, default=0.5, help="BlueSky's time step, s (0.5)")
    p.add_argument("--workdir", default=None, help="BlueSky's work directory (default: temporary)")
    p.add_argument("--json", default=None, help="write the report here (default: stdout)")
    args = p.parse_args(argv)
    if not Path(args.scenario).is_file():
        print(f"error: scenario not found: {args.scenario}", file=sys.stderr)
        return 2
    report = fly_scenario(args.scenario, args.duration_s, args.sim_dt, args.workdir)
    text = json.dumps(report, indent=1)
    if args.json:
        Path(args.json).write_text(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
