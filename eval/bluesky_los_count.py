r"""Count one day's losses of separation three ways, to explain why the counts differ.

    # 1. an exported day flown by BlueSky alone (eval/export_bluesky.py, RESO OFF)
    python eval/bluesky_los_count.py scenario /tmp/day.scn --hours 4 --json /tmp/scn.json
    # 2. a policy in the loop (eval/bluesky_fly.py's flight) and in our simulator
    python eval/bluesky_los_count.py loop nominal --seed 0 --hours 4 --json /tmp/loop.json
    python eval/bluesky_los_count.py ours nominal --seed 0 --hours 4 --json /tmp/ours.json
    # 3. the table: counts, and the pairs each run shares with the others
    python eval/bluesky_los_count.py compare /tmp/scn.json /tmp/loop.json /tmp/ours.json

``scenario`` flies a ``.scn`` headless (BlueSky's default settings plus ``simdt``, in a
temporary work directory, as ``marl_atc.bluesky_plugin.headless``) and counts:

* ``<tag>:bluesky``: BlueSky's own count, ``len(traf.cd.lospairs_all)`` (one per pair entry into
  its protected zone, ZONER/ZONEDH of the file, at its 1 s ASAS updates), and
  ``bluesky_inside``, those with both aircraft within the sector radius at the onset;
* ``c2_<dt>s``: the core's definition on the same flight: the C2 geometry (10 km / ±600 m,
  ``headless.pair_separation``) every ``dt`` s (1 and 5), among the aircraft that have not
  yet left the sector (an aircraft leaves at the first 5 s instant beyond the radius, as in
  the core), one event per pair entry; ``c2_all_1s``: every aircraft, at 1 s.

``loop`` / ``ours`` fly a policy on the evaluation day (``fly_in_bluesky`` / ``protocol.fly``)
and keep the core's LoS log.  Every mode writes the events (time, pair of agent ids) to
``--json``.  One BlueSky per process: run each ``scenario`` / ``loop`` in a process of its own.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def _fly_scenario(path: str, hours: float, sim_dt: float, ref_lat: float, ref_lon: float):
    from marl_atc.bluesky_plugin.headless import pair_separation
    from marl_atc.evaluation.bluesky_export import GeoReference
    from marl_atc.evaluation.bluesky_loop import _bluesky
    from marl_atc.sim.config import AirspaceConfig

    air, ref = AirspaceConfig(), GeoReference(ref_lat, ref_lon)
    bs = _bluesky(sim_dt, None)
    bs.stack.stack(f"IC {Path(path).resolve()}")
    ev: dict[str, list] = {"bluesky": [], "bluesky_inside": [], "c2_1s": [], "c2_5s": [],
                           "c2_all_1s": []}
    prev: dict[str, set] = {k: set() for k in ("c2_1s", "c2_5s", "c2_all_1s")}
    gone: set[int] = set()                  # agent ids that have left the sector
    n_seen = 0
    while bs.sim.simt < hours * 3600.0 - 1e-9:
        bs.sim.step()
        traf = bs.traf
        t = round(float(bs.sim.simt), 3)
        ids = np.array([int(a[2:]) for a in traf.id], np.int64)
        x, y = ref.to_xy(traf.lat, traf.lon)
        inside = np.hypot(x, y) <= air.radius_m
        new = traf.cd.lospairs_all[n_seen:]
        n_seen = len(traf.cd.lospairs_all)
        row = {a: k for k, a in enumerate(traf.id)}
        for pair in new:
            a, b = sorted(pair)
            e = [t, int(a[2:]), int(b[2:])]
            ev["bluesky"].append(e)
            if a in row and b in row and inside[row[a]] and inside[row[b]]:
                ev["bluesky_inside"].append(e)
        # samples on BlueSky's clock: whole seconds, decision instants at multiples of 5 s
        if t != round(t) or ids.size < 2:
            continue
        five = t % 5.0 == 0.0
        if five:                            # the core's exit rule, at its decision instants
            gone.update(ids[~inside].tolist())
        (i, j), _, sep = pair_separation(traf.lat, traf.lon, traf.alt, air)
        lost = sep < 1.0
        here = ~np.isin(ids, list(gone))
        for key, mask in (("c2_all_1s", lost), ("c2_1s", lost & here[i] & here[j]),
                          ("c2_5s", lost & here[i] & here[j])):
            if key == "c2_5s" and not five:
                continue
            now = {(int(min(ids[a], ids[b])), int(max(ids[a], ids[b])))
                   for a, b in zip(i[mask], j[mask], strict=True)}
            ev[key] += [[t, a, b] for a, b in sorted(now - prev[key])]
            prev[key] = now
    return ev


def _fly_policy(mode: str, policy_name: str, seed: int, hours: float, density: float):
    from marl_atc.baselines import make_policy
    from marl_atc.evaluation.config import TRAFFIC_PRESETS
    from marl_atc.evaluation.protocol import day_config, fly

    policy = make_policy(policy_name)
    config = day_config(density, hours * 3600.0, pairs_per_day_at_1x=TRAFFIC_PRESETS["spec"])
    if mode == "loop":
        from marl_atc.evaluation.bluesky_export import GeoReference
        from marl_atc.evaluation.bluesky_loop import BlueSkyFlight, fly_in_bluesky

        run = fly_in_bluesky(policy, config, seed, BlueSkyFlight(GeoReference()))
    else:
        run = fly(policy, config, [seed], compute_nominal=False)[0]
    log = run.los_log
    events = [[float(t), int(min(a, b)), int(max(a, b))]
              for a, b, t in zip(log["agent_i"], log["agent_j"], log["onset_s"], strict=True)]
    return {f"{mode}_{policy.name}": events}


def _compare(paths: list[str]) -> str:
    runs: dict[str, list] = {}
    for p in paths:
        runs.update(json.loads(Path(p).read_text())["events"])
    pairs = {k: {(a, b) for _, a, b in v} for k, v in runs.items()}
    keys = list(runs)
    lines = ["| count | events | pairs | " + " | ".join(f"pairs shared with {k}" for k in keys)
             + " |", "|---|---|---|" + "---|" * len(keys)]
    for k in keys:
        lines.append(f"| {k} | {len(runs[k])} | {len(pairs[k])} | "
                     + " | ".join(str(len(pairs[k] & pairs[o])) for o in keys) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__.split("\n\n", 1)[1])
    p.add_argument("mode", choices=["scenario", "loop", "ours", "compare"])
    p.add_argument("what", nargs="+", help="scenario: the .scn; loop/ours: the policy; "
                                           "compare: the --json files of earlier calls")
    p.add_argument("--hours", type=float, default=4.0, help="length of the day (default 4)")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed (loop/ours; default 0)")
    p.add_argument("--density", type=float, default=1.0, help="density (loop/ours; default 1)")
    p.add_argument("--sim-dt", type=float, default=0.5, help="BlueSky's time step (0.5 s)")
    p.add_argument("--ref-lat", type=float, default=0.0, help="export's centre latitude (0)")
    p.add_argument("--ref-lon", type=float, default=0.0, help="export's centre longitude (0)")
    p.add_argument("--tag", default=None, help="scenario: prefix of its counts' names "
                                               "(default: the file's stem)")
    p.add_argument("--json", default=None, help="write the counts and events here")
    args = p.parse_args(argv)
    if args.mode == "compare":
        print(_compare(args.what))
        return 0
    if len(args.what) != 1:
        print("error: give one scenario or policy", file=sys.stderr)
        return 2
    if args.mode == "scenario":
        if not Path(args.what[0]).is_file():
            print(f"error: scenario not found: {args.what[0]}", file=sys.stderr)
            return 2
        ev = _fly_scenario(args.what[0], args.hours, args.sim_dt, args.ref_lat, args.ref_lon)
        tag = args.tag if args.tag is not None else Path(args.what[0]).stem
        ev = {f"{tag}:{k}": v for k, v in ev.items()}
    else:
        if "torch" in sys.modules:
            sys.modules["torch"].set_num_threads(1)
        ev = _fly_policy(args.mode, args.what[0], args.seed, args.hours, args.density)
    counts = {k: len(v) for k, v in ev.items()}
    print(json.dumps(counts))
    if args.json:
        Path(args.json).write_text(json.dumps({"counts": counts, "events": ev}) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
