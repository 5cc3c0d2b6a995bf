"""Merge the ``runs.csv`` of several evaluation jobs into one set of results.

Cells flown as separate jobs (on different machines, or while other work held the cores) are
summarised together exactly as if one job had flown them: the per-run rows already hold every
metric (DEP included, computed against its twin in its own job), so the summary is recomputed
from the union of rows (the bootstrap intervals too: they depend on a cell's values only).  The
per-event los_severity.csv files are joined when every input has one.  The traffic picture is
copied from the first input that has one.
"""

from __future__ import annotations

import csv
import shutil
from collections.abc import Sequence
from pathlib import Path

from . import report
from .metrics import APPENDED_COUNT_COLUMNS, COUNT_COLUMNS, LATER_COLUMNS, METRICS

_NUMERIC = ("density", "seed", "duration_s", *METRICS, *COUNT_COLUMNS, *APPENDED_COUNT_COLUMNS)


def read_runs(path: Path) -> list[dict]:
    """Rows of one ``runs.csv`` with numeric columns as floats (empty cells → NaN).

    Columns added after results were first written (``metrics.LATER_COLUMNS``) may be absent
    (an older runs.csv): they read as NaN."""
    if not path.is_file():
        raise FileNotFoundError(f"no runs.csv in {path.parent}")
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    missing = [c for c in report.run_columns() if rows and c not in rows[0]]
    for r in rows if set(missing) <= set(LATER_COLUMNS) else ():
        r.update(dict.fromkeys(missing, "nan"))
    missing = [c for c in missing if c not in LATER_COLUMNS]
    if missing:
        raise ValueError(f"{path} lacks columns {missing}: not a marl_atc runs.csv")
    for r in rows:
        for c in _NUMERIC:
            r[c] = float(r[c]) if r[c] not in ("", "nan") else float("nan")
        r["seed"] = int(r["seed"])
    return rows


def read_severity(path: Path) -> list[dict]:
    """Rows of one los_severity.csv, as text (written back unchanged)."""
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        if tuple(reader.fieldnames or ()) != report.LOS_SEVERITY_COLUMNS:
            raise ValueError(f"{path} is not a marl_atc los_severity.csv (columns "
                             f"{reader.fieldnames})")
        return list(reader)


def merge_results(inputs: Sequence[str | Path], out_dir: str | Path, overwrite: bool = False
                  ) -> Path:
    """Write runs.csv, summary.csv, summary.md, metrics.md and plots/ of the merged inputs."""
    out = Path(out_dir)
    if (out / "summary.csv").exists() and not overwrite:
        raise FileExistsError(f"{out} already holds results; pass overwrite=True")
    rows: list[dict] = []
    seen: set[tuple] = set()
    for d in inputs:
        for r in read_runs(Path(d) / "runs.csv"):
            key = (r["method"], r["density"], r["checkpoint"], r["seed"])
            if key in seen:
                raise ValueError(f"run {key} appears in more than one input")
            seen.add(key)
            rows.append(r)
    summary = report.summarize(rows)
    meta = {"merged from": [str(d) for d in inputs],
            "seeds": sorted({r["seed"] for r in rows}),
            "duration_s": sorted({r["duration_s"] for r in rows}),
            "methods": list(dict.fromkeys(r["method"] for r in rows))}
    out.mkdir(parents=True, exist_ok=True)
    report.atomic_write_text(out / "runs.csv", report.runs_csv(rows))
    report.atomic_write_text(out / "summary.csv", report.summary_csv(summary))
    report.atomic_write_text(out / "summary.md", report.summary_markdown(summary, meta))
    report.atomic_write_text(out / "metrics.md", report.metrics_markdown())
    severity = [Path(d) / "los_severity.csv" for d in inputs]
    if all(p.is_file() for p in severity):
        report.atomic_write_text(out / "los_severity.csv", report.los_severity_csv(
            [r for p in severity for r in read_severity(p)]))
    report.box_plots(rows, out)
    for d in inputs:
        pic = Path(d) / "plots" / "traffic_hour.png"
        if pic.is_file():
            shutil.copyfile(pic, out / "plots" / "traffic_hour.png")
            break
    return out
