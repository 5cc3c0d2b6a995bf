"""Fly controllers on the stress suite: the CD&R literature's synthetic stress geometries at
several sizes, and a differential cross-entropy search for encounters where one controller
loses separation and another does not (``marl_atc.evaluation.stress`` defines both).

    python eval/stress.py --out results/stress
    python eval/stress.py --controllers nominal mvp model.pt --sizes 4 8 16 --families circle \\
        wall --variants 2 --search-iterations 4 --search-population 16 --seed 1 --out /tmp/s

Writes, in ``--out``: ``cases.csv`` (one row per case × controller: crashes, LoS events and
pairs, exits, % correct exits, extra manoeuvres; the search's worst cases as family
``search``), ``summary.md`` (per family × size × controller, then the search: best score per
iteration and every controller on the worst cases) and ``worst_cases.json`` (each search
direction's worst cases: parameters, aircraft, every controller's figures, the search's
history).  Every file is written atomically; existing ones are kept unless ``--overwrite``.

A controller is a baseline name (``nominal``, ``mvp``, ``mvp_goalhold_inside`` ...) or a
checkpoint path (``.pt``).  The search runs, for every controller of ``--search-against``
(default: the checkpoints, or every controller but the reference when none is given), both
directions against ``--search-reference`` (default ``mvp``): score LoS(A) − LoS(B) for A > B
and the reverse.  ``--search-iterations 0`` skips it.  Exit status 2 for bad arguments, an
unloadable controller or an existing output.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from marl_atc.atomic_io import atomic_write_text
from marl_atc.baselines import BASELINES
from marl_atc.evaluation.encounter_suite import DEFAULT_STEP_LIMIT
from marl_atc.evaluation.stress import (
    CASE_COLUMNS,
    FAMILIES,
    case_rows,
    differential_search,
    fly_cases,
    generate_cases,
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

OUTPUT_FILES = ("cases.csv", "summary.md", "worst_cases.json")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command line (``parser.error``, exit status 2, for a bad family, size or count)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "),
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--controllers", nargs="+", default=list(DEFAULT_CONTROLLERS),
                        help="baseline names or checkpoint paths (default: %(default)s)")
    parser.add_argument("--families", nargs="+", default=list(FAMILIES),
                        help=f"stress geometries (default: all of {list(FAMILIES)})")
    parser.add_argument("--sizes", nargs="+", type=int, default=[4, 8, 16, 24],
                        help="numbers of aircraft N per geometry (default: %(default)s)")
    parser.add_argument("--variants", type=int, default=1,
                        help="cases per family × size: the canonical one, then drawn rotations, "
                             "offsets, speeds and levels (default: %(default)s)")
    parser.add_argument("--search-iterations", type=int, default=4,
                        help="cross-entropy iterations per search direction, 0: no search "
                             "(default: %(default)s)")
    parser.add_argument("--search-population", type=int, default=16,
                        help="encounters per iteration (default: %(default)s)")
    parser.add_argument("--search-elite-frac", type=float, default=0.25,
                        help="elite fraction of the cross-entropy method (default: %(default)s)")
    parser.add_argument("--search-reference", default="mvp",
                        help="controller B of the differential search (default: %(default)s)")
    parser.add_argument("--search-against", nargs="+", default=None,
                        help="controllers searched against the reference, both directions "
                             "(default: the checkpoints among --controllers)")
    parser.add_argument("--worst", type=int, default=3,
                        help="worst cases kept per search direction (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the variants and the search (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=Path("results/stress"),
                        help="output folder (default: %(default)s)")
    parser.add_argument("--step-limit", type=int, default=DEFAULT_STEP_LIMIT,
                        help="decision steps (5 s) per case at most (default: %(default)s)")
    parser.add_argument("--torch-threads", type=int, default=1,
                        help="intra-op torch threads of the learned controllers; the batches are "
                             "small (default: %(default)s)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    args = parser.parse_args(argv)
    unknown = [f for f in args.families if f not in FAMILIES]
    if unknown:
        parser.error(f"unknown stress famil{'y' if len(unknown) == 1 else 'ies'} "
                     f"{', '.join(unknown)}; valid: {', '.join(FAMILIES)}")
    if min(args.sizes) < 2:
        parser.error(f"--sizes must be at least 2 aircraft, got {min(args.sizes)}")
    for name in ("variants", "search_population", "worst", "step_limit", "torch_threads"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be a positive integer, got "
                         f"{getattr(args, name)}")
    if args.search_iterations < 0:
        parser.error(f"--search-iterations must be >= 0, got {args.search_iterations}")
    if not 0.0 < args.search_elite_frac <= 1.0:
        parser.error(f"--search-elite-frac must be in (0, 1], got {args.search_elite_frac}")
    labels = [controller_label(c) for c in args.controllers]
    if len(set(labels)) != len(labels):
        parser.error(f"controllers with the same name: {labels}")
    return args


def _search_pairs(args: argparse.Namespace, labels: list[str]) -> list[tuple[str, str]]:
    """``(A, B)`` label pairs of the search, both directions per searched controller."""
    if args.search_iterations == 0:
        return []
    ref = controller_label(args.search_reference)
    if ref not in labels:
        raise ValueError(f"--search-reference {args.search_reference!r} is not among "
                         f"--controllers")
    if args.search_against is not None:
        against = [controller_label(c) for c in args.search_against]
        missing = [c for c in against if c not in labels]
        if missing:
            raise ValueError(f"--search-against {missing} not among --controllers")
    else:
        checkpoints = [lab for spec, lab in zip(args.controllers, labels, strict=True)
                       if spec not in BASELINES]
        against = checkpoints or [lab for lab in labels if lab not in (ref, "nominal", "noop")]
    pairs = []
    for c in against:
        if c != ref:
            pairs += [(c, ref), (ref, c)]
    return pairs


def _search_json(searches, worst_records) -> list[dict]:
    by_case: dict[str, dict] = {}
    for r in worst_records:
        by_case.setdefault(r.case_id, {})[r.controller] = r.figures()
    out = []
    for s in searches:
        out.append(dict(
            controller_a=s.controller_a, controller_b=s.controller_b,
            score="los_events(controller_a) - los_events(controller_b)", seed=s.seed,
            stream=s.stream, best_score_per_iteration=[float(x) for x in s.cem.best_history],
            feasible_per_iteration=[int(x) for x in (s.cem.scores > -float("inf")).sum(axis=1)],
            worst=[dict(rank=k, case_id=w.case.case_id, iteration=w.iteration, index=w.index,
                        score=w.score, flight_seed=w.case.flight_seed, params=w.case.params,
                        u=[float(x) for x in w.u], aircraft=w.case.items(),
                        figures=by_case.get(w.case.case_id, {}))
                   for k, w in enumerate(s.worst)]))
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the suite; returns the exit status."""
    args = parse_args(argv)
    out: Path = args.out
    existing = existing_outputs(out, OUTPUT_FILES)
    if existing and not args.overwrite:
        print(f"error: {existing[0]} exists; pass --overwrite to replace it", file=sys.stderr)
        return 2
    labels = [controller_label(c) for c in args.controllers]
    try:
        pairs = _search_pairs(args, labels)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:
        cases = generate_cases(args.families, args.sizes, args.variants, args.seed)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:
        policies = [(label, policy) for label, _, policy in make_controllers(args.controllers)]
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    import torch
    from tqdm import tqdm

    torch.set_num_threads(args.torch_threads)
    by_label = dict(policies)
    records, wall_s = [], {}
    for label, policy in policies:
        t0 = time.perf_counter()
        with tqdm(total=len(cases), desc=label, unit="case", leave=False) as bar:
            # one batch per controller: every case is an airspace of one simulator
            records += fly_cases([(label, policy)], cases, step_limit=args.step_limit,
                                 progress=bar.update)
        wall_s[label] = round(time.perf_counter() - t0, 1)
    searches = []
    for stream, (a, b) in enumerate(pairs):
        t0 = time.perf_counter()
        total = args.search_iterations * args.search_population * 2
        with tqdm(total=total, desc=f"search {a} > {b}", unit="flight", leave=False) as bar:
            searches.append(differential_search(
                (a, by_label[a]), (b, by_label[b]), seed=args.seed, stream=stream,
                iterations=args.search_iterations, population=args.search_population,
                elite_frac=args.search_elite_frac, n_worst=args.worst,
                step_limit=args.step_limit, progress=bar.update))
        wall_s[f"search {a} > {b}"] = round(time.perf_counter() - t0, 1)
    worst_cases = [w.case for s in searches for w in s.worst]
    worst_records = fly_cases(policies, worst_cases, step_limit=args.step_limit) \
        if worst_cases else []
    meta = {"seed": args.seed, "families": list(args.families), "sizes": list(args.sizes),
            "variants per family × size": args.variants, "step limit": args.step_limit,
            "controllers": {label: spec for label, spec in zip(labels, args.controllers,
                                                               strict=True)},
            "search": (f"{args.search_iterations} iterations × {args.search_population} "
                       f"encounters, elite fraction {args.search_elite_frac}, directions "
                       f"{[f'{a} > {b}' for a, b in pairs]}") if pairs else "none",
            "wall time (s)": wall_s}
    summary = summarise(records)
    atomic_write_text(out / "cases.csv", csv_text(case_rows(records + worst_records), CASE_COLUMNS))
    atomic_write_text(out / "summary.md", summary_markdown(summary, searches, meta,
                                                           worst_records))
    atomic_write_text(out / "worst_cases.json",
                      json.dumps(dict(meta=meta, searches=_search_json(searches, worst_records)),
                                 indent=1) + "\n")
    for label in labels:
        sel = [r for r in records if r.controller == label]
        print(f"{label}: {sum(r.los_events for r in sel)} LoS events, "
              f"{sum(r.crash_events for r in sel)} crashes over {len(sel)} cases "
              f"({wall_s[label]:.1f} s)")
    for s in searches:
        best = f"{s.worst[0].score:g}" if s.worst else "–"
        print(f"search {s.direction}: best score {best} (per iteration "
              f"{[float(x) for x in s.cem.best_history]})")
    print(f"wrote {out}/{{{','.join(OUTPUT_FILES)}}}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
