"""Write an evaluation day as a BlueSky scenario file (``.scn``).

    python eval/export_bluesky.py --out results/bluesky/day_s0.scn
    python eval/export_bluesky.py --out /tmp/h1.scn --density 1.5 --seed 2 --hours 1 --resolver mvp
    python eval/export_bluesky.py --out /tmp/noop.scn --hours 1 --no-targets   # straight flight

The aircraft are exactly those the evaluation flies at that seed (same traffic preset, density
and duration); conversions and the scenario layout are documented in
``marl_atc.evaluation.bluesky_export``.  Open the file in BlueSky with ``IC <path>``.  Exit status
2 on an invalid argument, with nothing written.
"""

from __future__ import annotations

import argparse
import sys

from marl_atc.evaluation.bluesky_export import RESOLVERS, GeoReference, export_day
from marl_atc.evaluation.config import TRAFFIC_PRESETS
from marl_atc.evaluation.protocol import DAY_S
from marl_atc.sim.config import CPA_LOOKAHEAD_S


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="the .scn file to write (atomically)")
    p.add_argument("--preset", choices=sorted(TRAFFIC_PRESETS), default="spec",
                   help="traffic preset (pairs per day at 1x): spec 650, paper_count 442")
    p.add_argument("--density", type=float, default=1.0, help="traffic density (default 1.0)")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed (default 0)")
    p.add_argument("--hours", type=float, default=DAY_S / 3600.0,
                   help="length of the day in hours (default 24, the evaluation day)")
    p.add_argument("--resolver", choices=sorted(RESOLVERS), default="none",
                   help="BlueSky conflict handling: none = detect only (ASAS ON, RESO OFF), "
                        "mvp = RESO MVP, off = ASAS OFF (default none)")
    p.add_argument("--no-targets", action="store_true",
                   help="omit the ALT/SPD/HDG commands to the desired state: every aircraft "
                        "flies straight and level (our noop policy)")
    p.add_argument("--ref-lat", type=float, default=0.0,
                   help="latitude of the airspace centre, degrees (default 0)")
    p.add_argument("--ref-lon", type=float, default=0.0,
                   help="longitude of the airspace centre, degrees (default 0)")
    p.add_argument("--actype", default="B744", help="BlueSky aircraft type (default B744)")
    p.add_argument("--dtlook", type=float, default=CPA_LOOKAHEAD_S,
                   help="BlueSky conflict look-ahead DTLOOK, s (default %(default)g: our CPA "
                        "look-ahead)")
    area = p.add_mutually_exclusive_group()
    area.add_argument("--delete-area", action="store_true",
                      help="define the sector as BlueSky deletion area, so BlueSky deletes an "
                           "aircraft once it leaves it (as our core does); off by default "
                           "(aircraft fly on after leaving the sector, as in the paper's "
                           "comparison).  The area is a 360-sided polygon around the circle "
                           "(docs/bluesky.md, 'The deletion area')")
    # The old opt-out, now the default; still accepted so that existing commands run.
    area.add_argument("--no-delete-area", action="store_true", help=argparse.SUPPRESS)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        ref = GeoReference(args.ref_lat, args.ref_lon)
        day = export_day(args.out, density=args.density, seed=args.seed,
                         traffic_preset=args.preset, duration_s=args.hours * 3600.0,
                         resolver=args.resolver, targets=not args.no_targets, ref=ref,
                         actype=args.actype, dtlook_s=args.dtlook,
                         delete_at_exit=args.delete_area)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {day.table.shape[0]} aircraft ({args.preset}, density {args.density:g}, "
          f"seed {args.seed}, {args.hours:g} h, resolver {args.resolver}) to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
