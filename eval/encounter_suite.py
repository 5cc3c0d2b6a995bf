"""Fly controllers on the encounter-family suite (multi-aircraft encounters unlike the training
pairs; ``marl_atc.evaluation.encounter_suite`` defines the families).

    python eval/encounter_suite.py --out results/encounter-suite
    python eval/encounter_suite.py --controllers nominal mvp planner --families converge_5 \
        random --per-family 50 --seed 1 --out /tmp/suite --overwrite

Writes, in ``--out``: ``encounters.csv`` (one row per controller × encounter),
``summary.csv`` and ``summary.md`` (per controller × family and over all families: encounters,
encounters with a loss of separation, LoS events, crashes, % correct exits of the aircraft) and
``scenarios.json`` (every encounter's aircraft, to replay one with ``traffic.scenario``).  Every
file is written atomically; existing ones are kept unless ``--overwrite``.  A controller is a
baseline name (``nominal``, ``mvp``, ``mvp_goalhold_inside``, ``planner`` ...) or a checkpoint
path (``.pt``).  Exit status 2 for bad arguments, an unloadable controller or an existing output.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from marl_atc.atomic_io import atomic_write_text
from marl_atc.evaluation.encounter_suite import (
    DEFAULT_STEP_LIMIT,
    ENCOUNTER_COLUMNS,
    FAMILIES,
    SUMMARY_COLUMNS,
    encounter_rows,
    fly_encounters,
    generate_suite,
    summarise,
    summary_markdown,
)
from marl_atc.evaluation.suite_cli import (
    DEFAULT_CONTROLLERS,
    controller_label,
    csv_text,
    existing_outputs,
    make_controllers,
)

OUTPUT_FILES = ("encounters.csv", "scenarios.json", "summary.csv", "summary.md")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command line (``parser.error``, exit status 2, for a bad family or count)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "),
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--controllers", nargs="+", default=list(DEFAULT_CONTROLLERS),
                        help="baseline names or checkpoint paths (default: %(default)s)")
    parser.add_argument("--families", nargs="+", default=list(FAMILIES),
                        help=f"encounter families (default: all of {list(FAMILIES)})")
    parser.add_argument("--per-family", type=int, default=20,
                        help="encounters per family (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="suite seed (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=Path("results/encounter-suite"),
                        help="output folder (default: %(default)s)")
    parser.add_argument("--step-limit", type=int, default=DEFAULT_STEP_LIMIT,
                        help="decision steps (5 s) per encounter at most (default: %(default)s)")
    parser.add_argument("--batch-size", type=int, default=64,
                        help="encounters flown together in one simulator (default: %(default)s)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    args = parser.parse_args(argv)
    unknown = [f for f in args.families if f not in FAMILIES]
    if unknown:
        parser.error(f"unknown encounter famil{'y' if len(unknown) == 1 else 'ies'} "
                     f"{', '.join(unknown)}; valid: {', '.join(FAMILIES)}")
    for name in ("per_family", "step_limit", "batch_size"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be a positive integer, got "
                         f"{getattr(args, name)}")
    labels = [controller_label(c) for c in args.controllers]
    if len(set(labels)) != len(labels):
        parser.error(f"controllers with the same name: {labels}")
    return args


def main(argv: list[str] | None = None) -> int:
    """Run the suite; returns the exit status."""
    args = parse_args(argv)
    out: Path = args.out
    existing = existing_outputs(out, OUTPUT_FILES)
    if existing and not args.overwrite:
        print(f"error: {existing[0]} exists; pass --overwrite to replace it", file=sys.stderr)
        return 2
    try:
        policies = make_controllers(args.controllers)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    encounters = generate_suite(args.families, args.per_family, args.seed)

    from tqdm import tqdm

    records, wall_s = [], {}
    for label, _, policy in policies:
        t0 = time.perf_counter()
        with tqdm(total=len(encounters), desc=label, unit="enc", leave=False) as bar:
            records += fly_encounters(policy, encounters, controller=label,
                                      step_limit=args.step_limit, batch_size=args.batch_size,
                                      progress=bar.update)
        wall_s[label] = time.perf_counter() - t0
    summary = summarise(records)
    meta = {"seed": args.seed, "families": list(args.families),
            "encounters per family": args.per_family, "step limit": args.step_limit,
            "controllers": {label: spec for label, spec, _ in policies},
            "wall time (s)": {k: round(v, 1) for k, v in wall_s.items()}}
    scenarios = [dict(family=e.family, index=e.index, flight_seed=e.flight_seed,
                      aircraft=e.items()) for e in encounters]
    atomic_write_text(out / "encounters.csv", csv_text(encounter_rows(records), ENCOUNTER_COLUMNS))
    atomic_write_text(out / "scenarios.json", json.dumps(scenarios, indent=1) + "\n")
    atomic_write_text(out / "summary.csv", csv_text(summary, SUMMARY_COLUMNS))
    atomic_write_text(out / "summary.md", summary_markdown(summary, meta))
    for row in summary:
        if row["family"] == "all":
            print(f"{row['controller']}: LoS in {row['encounters_with_los']} of "
                  f"{row['encounters']} encounters, {row['los_events']} LoS events, "
                  f"{row['crash_events']} crashes, {row['correct_exit_pct']:.1f} % correct exits "
                  f"({wall_s[row['controller']]:.1f} s)")
    print(f"wrote {out}/{{{','.join(OUTPUT_FILES)}}}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
