"""Regenerate a results directory's box plots from its runs.csv:

    python eval/plot.py RESULTS_DIR [--out DIR]

Reads ``RESULTS_DIR/runs.csv`` (as written by ``eval/evaluate.py`` or ``eval/merge.py``) and
writes ``DIR/plots/box_<metric>.png`` (``DIR`` defaults to ``RESULTS_DIR``) with the plotting
function of the evaluation itself (``marl_atc.evaluation.report.box_plots``), so the pictures
are those the evaluation drew.  A metric with no value in any run (a column added after the
results were written, read as NaN) gets no plot rather than an empty one.  Every file is written
atomically (temporary file, then ``os.replace``).

Not regenerated: ``plots/traffic_hour.png``, the tracks of one hour of traffic.  It is drawn from
the aircraft positions of a simulated day, which runs.csv does not hold; re-run the evaluation
(``eval/evaluate.py``) to draw it.

Exit status 2, with a one-line message and nothing written, when runs.csv is missing, empty,
truncated or not a marl_atc runs.csv.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from marl_atc.evaluation import report
from marl_atc.evaluation.merge import read_runs
from marl_atc.evaluation.metrics import METRICS

__all__ = ["PlotError", "load_runs", "main", "plot_results"]


class PlotError(Exception):
    """An input problem that stops the plots (missing or unreadable runs.csv)."""


def load_runs(path: Path) -> list[dict]:
    """The rows of ``path`` (a runs.csv), numeric columns as floats.

    Raises:
        PlotError: the file is missing, empty (no runs), has a row with a different number of
            fields than its header (a truncated or hand-damaged file), a non-numeric metric or
            lacks columns; the message names the file.
    """
    if not path.is_file():
        raise PlotError(f"no runs.csv in {path.parent} (expected {path})")
    # read_runs turns a short row's missing cells into None and fails with an opaque TypeError;
    # checking the shape first names the line instead.
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            lines = list(csv.reader(fh))
    except (UnicodeDecodeError, csv.Error) as err:
        raise PlotError(f"{path} is not a text CSV file ({err})") from err
    if len(lines) < 2:
        raise PlotError(f"{path} holds no runs (empty, or a header without rows)")
    width = len(lines[0])
    for number, fields in enumerate(lines[1:], start=2):
        if len(fields) != width:
            raise PlotError(f"{path} line {number} has {len(fields)} fields, the header has "
                            f"{width}: the file is truncated or damaged")
    try:
        return read_runs(path)
    except ValueError as err:
        raise PlotError(f"{path} is not a marl_atc runs.csv ({err})") from err


def plot_results(results_dir: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Write ``out_dir/plots/box_<metric>.png`` from ``results_dir/runs.csv``.

    Args:
        results_dir: a results directory holding ``runs.csv``.
        out_dir: where the ``plots/`` folder goes (default: ``results_dir``); created if needed.

    Returns:
        The paths written, one per metric with at least one value.

    Raises:
        PlotError: see :func:`load_runs`.
    """
    results_dir = Path(results_dir)
    rows = load_runs(results_dir / "runs.csv")
    out = Path(out_dir) if out_dir is not None else results_dir
    return report.box_plots(rows, out, metrics=plotted_metrics(rows))


def plotted_metrics(rows: Sequence[dict]) -> list[str]:
    """The metrics of ``METRICS`` with a value (not NaN) in at least one row."""
    return [m for m in METRICS if any(not math.isnan(r[m]) for r in rows)]


def main(argv: Sequence[str] | None = None) -> int:
    """Command line; returns the exit status (0, or 2 on an input error)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results_dir", type=Path, help="results directory holding runs.csv")
    parser.add_argument("--out", type=Path, default=None,
                        help="write DIR/plots/ instead of RESULTS_DIR/plots/")
    args = parser.parse_args(argv)
    try:
        paths = plot_results(args.results_dir, args.out)
    except PlotError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    where = paths[0].parent if paths else (args.out or args.results_dir) / "plots"
    print(f"wrote {len(paths)} plots to {where}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
