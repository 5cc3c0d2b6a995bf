"""Benchmark suite driver: prints a table and (optionally) writes JSON.

Run: ``.venv/bin/python benchmarks/run.py [--quick] [--out results.json] [--only core,scaling]``

Sections (one module each, see their docstrings): ``core`` (simulation core throughput and the
24-h single airspace), ``scaling`` (step cost against aircraft count), ``pettingzoo``,
``torchrl``, ``training`` (GAT/GCN end to end, 5000-episode projection), ``avoidance`` (the
learned-avoidance training path, committed recipe beside ``training=avoid_fast``) and
``evaluation`` (24-h GAT day, 25-run cell) and ``planner`` (the look-ahead search teacher:
aircraft-decisions/s, its 24-h 1× day, its cost against its base rule's).  ``--quick`` (about
a minute) uses fewer steps and flies partial days scaled up (each such figure says so in its
note); the full run takes several minutes.
Rates come from CPU time (``time.process_time``), with the wall-time rate beside them; every
figure carries the machine's core count, torch threads and the command's settings.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import Result, machine  # noqa: E402

SECTIONS = ("core", "scaling", "pettingzoo", "torchrl", "training", "avoidance", "evaluation",
            "planner")
MODULES = {"core": "bench_core", "scaling": "bench_scaling", "pettingzoo": "bench_pettingzoo",
           "torchrl": "bench_torchrl", "training": "bench_training",
           "avoidance": "bench_avoidance", "evaluation": "bench_eval",
           "planner": "bench_planner"}


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    if abs(v) >= 100:
        return f"{v:,.0f}"
    if abs(v) >= 1:
        return f"{v:.2f}"
    return f"{v:.3g}"


def table(results: list[Result]) -> str:
    rows = [("section", "figure", "value (CPU)", "unit", "wall-based", "target", "met",
             "vs reference")]
    for r in results:
        met = "" if r.target_met is None else ("yes" if r.target_met else "NO")
        rows.append((r.section, r.name, _fmt(r.value), r.unit, _fmt(r.value_wall),
                     r.target or "", met, r.reference or ""))
    widths = [max(len(row[k]) for row in rows) for k in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
             for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    notes = [f"  [{r.section}] {r.name}: {r.note}" for r in results if r.note]
    return "\n".join(lines + ["", "notes:"] + notes)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="about a minute, partial days scaled")
    ap.add_argument("--out", type=Path, help="write the results as JSON here")
    ap.add_argument("--only", default=",".join(SECTIONS),
                    help=f"comma-separated sections (default all: {','.join(SECTIONS)})")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads (default 1, as training uses; 0 = leave torch's default)")
    args = ap.parse_args(argv)
    chosen = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = [s for s in chosen if s not in SECTIONS]
    if unknown:
        ap.error(f"unknown section(s) {unknown}; choose from {SECTIONS}")
    try:
        import torch

        if args.threads:
            torch.set_num_threads(args.threads)
    except ImportError:  # pragma: no cover
        pass
    import importlib

    info = machine()
    settings = {"quick": args.quick, "sections": chosen, "threads": args.threads,
                "argv": sys.argv[1:] if argv is None else argv}
    print(f"machine: {info['cpu_count']} cores, torch threads {info.get('torch_threads')}, "
          f"numpy {info.get('numpy')}, torch {info.get('torch')}, "
          f"load {info.get('loadavg_1min', float('nan')):.2f}; settings: {settings}",
          flush=True)
    results: list[Result] = []
    t0 = time.perf_counter()
    for section in chosen:
        s0 = time.perf_counter()
        mod = importlib.import_module(MODULES[section])
        out = mod.run(args.quick)
        results += out
        print(f"  {section}: {len(out)} figures in {time.perf_counter() - s0:.1f} s wall",
              flush=True)
    total = time.perf_counter() - t0
    print()
    print(table(results))
    print(f"\ntotal {total:.1f} s wall")
    if args.out:
        payload = {"machine": info, "settings": settings, "total_wall_s": total,
                   "results": [{**r.as_dict(), "machine": {k: info.get(k) for k in
                                                           ("cpu_count", "torch_threads")},
                                "command_settings": settings} for r in results]}
        args.out.write_text(json.dumps(payload, indent=2, default=float))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
