r"""Fly policies inside the BlueSky simulator (BlueSky in the loop) and write a sim-to-sim table.

    python eval/bluesky_fly.py nominal mvp --seeds 0 1 2 --hours 4 \
        --out-dir results/bluesky-in-the-loop
    python eval/bluesky_fly.py \
        results/learned-control/checkpoints/gat-rl_goalhold_inside16m_seed0.pt \
        --seeds 0 --hours 1 --out-dir /tmp/bs --ours /tmp/ours/runs.csv

Each policy (a baseline name or a checkpoint .pt) flies the evaluation days (Poisson traffic at
``--density``, seeded as ``eval/evaluate.py`` seeds them) with every 5 s decision step flown by
BlueSky through its Python API: BlueSky's states go into a mirror of our simulator, the policy
acts on it unchanged, its heading/altitude/speed commands go to BlueSky's autopilot, and the
metrics are the evaluation's, counted from BlueSky's positions (``marl_atc.evaluation.
bluesky_loop``).  Writes ``bluesky_runs.csv`` (the columns of evaluate.py's runs.csv) to
``--out-dir``; with ``--ours`` (the runs.csv of ``eval/evaluate.py`` on the same days) also
``comparison.csv`` and ``comparison.md``.  Needs ``pip install -e '.[bluesky]'``.  Exit
status 2 on an invalid argument (unknown policy, missing checkpoint, BlueSky not installed),
with nothing written.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__.split("\n\n", 1)[1])
    p.add_argument("policies", nargs="*", help="baseline names (nominal, mvp, ...) or "
                                               "checkpoint paths (.pt)")
    p.add_argument("--runs", nargs="+", default=None,
                   help="instead of flying: the bluesky_runs.csv files of earlier calls (e.g. "
                        "one per policy and seed, flown in parallel), combined with --ours")
    p.add_argument("--out-dir", required=True, help="folder for the result files")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2],
                   help="evaluation seeds (default 0 1 2)")
    p.add_argument("--hours", type=float, default=4.0, help="length of each day (default 4)")
    p.add_argument("--density", type=float, default=1.0, help="traffic density (default 1)")
    p.add_argument("--preset", default="spec",
                   help="traffic preset, as evaluate.py's traffic_preset (default spec)")
    p.add_argument("--ours", default=None,
                   help="runs.csv of eval/evaluate.py on the same days: write the comparison")
    p.add_argument("--sim-dt", type=float, default=0.5,
                   help="BlueSky's time step, s; must divide 5 (default 0.5)")
    p.add_argument("--actype", default="B744", help="BlueSky aircraft type (default B744)")
    p.add_argument("--ref-lat", type=float, default=0.0,
                   help="latitude of the airspace centre in BlueSky, degrees (default 0)")
    p.add_argument("--ref-lon", type=float, default=0.0,
                   help="longitude of the airspace centre in BlueSky, degrees (default 0)")
    return p.parse_args(argv)


def _check(args: argparse.Namespace):
    """Everything that can be checked before the (long) flights; returns ``(policies,
    config, flight, ours rows)``.  Raises ``ValueError`` / ``FileNotFoundError`` /
    ``ImportError``."""
    import math

    from marl_atc.baselines import make_policy
    from marl_atc.evaluation.bluesky_export import GeoReference
    from marl_atc.evaluation.config import TRAFFIC_PRESETS
    from marl_atc.evaluation.protocol import day_config

    if args.preset not in TRAFFIC_PRESETS:
        raise ValueError(f"--preset must be one of {sorted(TRAFFIC_PRESETS)}, got "
                         f"{args.preset!r}")
    if not (math.isfinite(args.hours) and args.hours > 0):
        raise ValueError(f"--hours must be positive, got {args.hours}")
    if not (math.isfinite(args.density) and args.density > 0):
        raise ValueError(f"--density must be positive, got {args.density}")
    if any(s < 0 for s in args.seeds) or len(set(args.seeds)) != len(args.seeds):
        raise ValueError(f"--seeds must be distinct integers >= 0, got {args.seeds}")
    policies = [make_policy(p) for p in args.policies]
    if "torch" in sys.modules:       # a learned policy: one thread (the machine is shared)
        sys.modules["torch"].set_num_threads(1)
    names = [p.name for p in policies]
    if len(set(names)) != len(names):
        raise ValueError(f"two policies share a method name: {names}")
    ours = None
    if args.ours is not None:
        from marl_atc.evaluation.merge import read_runs

        ours = read_runs(Path(args.ours))
    config = day_config(args.density, args.hours * 3600.0,
                        pairs_per_day_at_1x=TRAFFIC_PRESETS[args.preset])
    from marl_atc.evaluation.bluesky_loop import BlueSkyFlight

    flight = BlueSkyFlight(GeoReference(args.ref_lat, args.ref_lon), sim_dt_s=args.sim_dt,
                           actype=args.actype)
    flight.sub_steps(config.airspace.decision_dt_s)      # the time step divides 5 s
    return policies, config, flight, ours


def _combine(args: argparse.Namespace) -> int:
    """``--runs``: the table of BlueSky runs flown by earlier calls."""
    from marl_atc.evaluation.merge import read_runs

    try:
        if args.policies:
            raise ValueError("give either policies to fly or --runs, not both")
        if args.ours is None:
            raise ValueError("--runs needs --ours")
        rows = [r for path in args.runs for r in read_runs(Path(path))]
        _write(args, rows, read_runs(Path(args.ours)))
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.runs is not None:
        return _combine(args)
    try:
        if not args.policies:
            raise ValueError("name at least one policy (or pass --runs)")
        policies, config, flight, ours = _check(args)
    except (ValueError, FileNotFoundError, ImportError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    from marl_atc.evaluation.bluesky_loop import fly_in_bluesky
    from marl_atc.evaluation.metrics import all_metrics

    rows = []
    for policy, source in zip(policies, args.policies, strict=True):
        checkpoint = source if source.endswith(".pt") else ""
        for seed in args.seeds:
            t0 = time.perf_counter()
            run = fly_in_bluesky(policy, config, seed, flight)
            rows.append({"method": policy.name, "density": args.density,
                         "checkpoint": checkpoint, "seed": seed, "duration_s": run.duration_s,
                         **all_metrics(run)})
            print(f"{policy.name} seed {seed}: {run.n_spawned} aircraft, "
                  f"{rows[-1]['conflicts_solved_pct']:.1f} % solved, "
                  f"{rows[-1]['los_per_hour']:.2f} LoS/h, {run.crash_events} crashes in BlueSky "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    try:
        _write(args, rows, ours)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


def _write(args: argparse.Namespace, rows: list[dict], ours: list[dict] | None) -> None:
    """Write bluesky_runs.csv and, with ``ours``, comparison.csv / comparison.md (the
    comparison is checked before anything is written)."""
    from marl_atc.evaluation import report
    from marl_atc.evaluation.bluesky_loop import (
        comparison_columns,
        comparison_markdown,
        comparison_rows,
    )

    table = comparison_rows(ours, rows) if ours is not None else None
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report.atomic_write_text(out / "bluesky_runs.csv", report.runs_csv(rows))
    written = ["bluesky_runs.csv"]
    if table is not None:
        seeds = " ".join(str(s) for s in sorted({int(r["seed"]) for r in rows}))
        hours = ", ".join(f"{h:g}" for h in sorted({r["duration_s"] / 3600.0 for r in rows}))
        density = ", ".join(f"{d:g}x" for d in sorted({float(r["density"]) for r in rows}))
        meta = {"days": f"{hours} h, density {density}, seeds {seeds}",
                "BlueSky": f"bluesky-simulator {_version()}, aircraft type {args.actype}, "
                           f"time step {args.sim_dt:g} s, centre {args.ref_lat:g}° N "
                           f"{args.ref_lon:g}° E",
                "ours": args.ours}
        report.atomic_write_text(out / "comparison.csv",
                                 report.csv_table(comparison_columns(), table))
        report.atomic_write_text(out / "comparison.md", comparison_markdown(table, meta))
        written += ["comparison.csv", "comparison.md"]
    print(f"wrote {', '.join(written)} to {out}")


def _version() -> str:
    from marl_atc.evaluation.bluesky_loop import bluesky_version

    return bluesky_version() or "?"


if __name__ == "__main__":
    sys.exit(main())
