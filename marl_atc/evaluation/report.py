"""Result files of an evaluation: runs.csv, summary.csv, summary.md, metrics.md and plots.

Every file is written atomically (a temporary file in the same directory, then ``os.replace``),
so an interrupted job never leaves a half-written table.  Numbers are formatted with a fixed
format (``%.10g``), so identical runs give byte-identical CSVs (the bootstrap intervals of
summary.csv included: :mod:`.bootstrap` draws from its own seeded generator).

Column order: older readers index runs.csv and summary.csv by name or by position, so columns
added later go after the existing ones (runs.csv: ``APPENDED_METRICS`` after the counts;
summary.csv: the ``_ci_lo`` / ``_ci_hi`` columns after every ``_median`` / ``_iqr`` one).
"""

from __future__ import annotations

import csv
import io
import math
import re
import textwrap
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from marl_atc.atomic_io import atomic_write_bytes, atomic_write_text

from .bootstrap import BOOTSTRAP_LEVEL, BOOTSTRAP_RESAMPLES, median_ci
from .metrics import (
    APPENDED_COUNT_COLUMNS,
    APPENDED_METRICS,
    COUNT_COLUMNS,
    METRIC_LABELS,
    METRICS,
)
from .severity import LOS_SEVERITY_DTYPE

__all__ = ["LOS_SEVERITY_COLUMNS", "METRIC_LABELS", "PAPER_TABLE_I", "PAPER_TRAFFIC",
           "RUN_KEY_COLUMNS", "SUMMARY_KEY_COLUMNS", "TABLE_I_METRICS", "atomic_write_bytes",
           "atomic_write_text", "csv_table", "los_severity_csv", "los_severity_rows",
           "metrics_markdown", "runs_csv", "summarize", "summary_csv", "summary_markdown",
           "summary_title"]

RUN_KEY_COLUMNS = ("method", "density", "checkpoint", "seed", "duration_s")
SUMMARY_KEY_COLUMNS = ("method", "density", "n_runs")
TABLE_I_METRICS = ("avg_delay_s", "avg_extra_maneuvers", "crashes", "conflicts_solved_pct",
                   "correct_exit_pct")
TABLE_I_HEADERS = tuple(METRICS[m].header for m in TABLE_I_METRICS)
#: The other two tables of summary.md (headers and decimals from the metric registry).
SOLVABLE_TABLE_METRICS = ("conflicts_solved_pct", "solvable_conflicts_pct",
                          "solved_of_solvable_pct")
FIELD_TABLE_METRICS = ("los_per_hour", "ipr", "dep", "dep_los", "conflicts_solved_pair_pct",
                       "mean_aircraft", "max_aircraft")
SAFETY_TABLE_METRICS = ("crashes", "nmac_per_h", "los_per_hour", "los_min_sep_median_m",
                        "los_min_sep_min_m", "los_min_sep_norm_median", "los_min_sep_norm_min")
#: The metrics whose bootstrap intervals summary.md shows (summary.csv has every metric's).
CI_TABLE_METRICS = (*TABLE_I_METRICS, "nmac_per_h", "los_per_hour", "los_min_sep_min_m")
#: los_severity.csv: one row per loss of separation of every run (``LOS_SEVERITY_DTYPE``).
LOS_SEVERITY_COLUMNS = ("method", "density", "checkpoint", "seed", *LOS_SEVERITY_DTYPE.names)

# METRIC_LABELS (plot title and axis label with unit of every metric) is the metric registry's,
# re-exported here.

#: Paper Table I (docs/model.md §8): (method, density) → {metric: (median, IQR)}.
PAPER_TABLE_I = {
    ("GCN", 1.0): dict(zip(TABLE_I_METRICS, ((45.1, 91), (60.5, 27), (5, 5), (85.6, 4),
                                              (68.8, 6)), strict=True)),
    ("GCN", 1.5): dict(zip(TABLE_I_METRICS, ((58.6, 101), (64.1, 23), (8, 5), (82.9, 4),
                                              (67.6, 6)), strict=True)),
    ("GAT", 1.0): dict(zip(TABLE_I_METRICS, ((5.3, 2), (64.5, 5), (0, 1), (89.8, 2),
                                              (75.5, 3)), strict=True)),
    ("GAT", 1.5): dict(zip(TABLE_I_METRICS, ((5.6, 3), (67.7, 6), (1, 1), (88.1, 1),
                                              (72.2, 2)), strict=True)),
}
#: Paper §VI: density → (mean, max) aircraft in the airspace.
PAPER_TRAFFIC = {1.0: (11, 25), 1.5: (16, 35)}


# ---------------------------------------------------------------------------- writing
# Every file goes through marl_atc.atomic_io (atomic_write_bytes / atomic_write_text).


def fmt(value) -> str:
    """Fixed CSV formatting: ints as ints, floats ``%.10g``, NaN as ``nan``."""
    if isinstance(value, str):
        return value
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    v = float(value)
    if math.isnan(v):
        return "nan"
    if v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    return format(v, ".10g")


def csv_table(header: Sequence[str], rows: Iterable[dict]) -> str:
    """CSV text of ``rows`` (dicts) under ``header``, every value through :func:`fmt`."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow([fmt(row[h]) for h in header])
    return buf.getvalue()


def run_columns() -> list[str]:
    """runs.csv's columns: the run's keys, the metrics, the raw counts, then the metrics and
    counts appended later (``APPENDED_METRICS``, ``APPENDED_COUNT_COLUMNS``)."""
    return [*RUN_KEY_COLUMNS, *(m for m in METRICS if m not in APPENDED_METRICS),
            *COUNT_COLUMNS, *APPENDED_METRICS, *APPENDED_COUNT_COLUMNS]


def summary_columns() -> list[str]:
    """summary.csv's columns: the cell's keys, ``<metric>_median`` and ``<metric>_iqr`` of
    every metric, then ``<metric>_ci_lo`` and ``<metric>_ci_hi`` of every metric."""
    cols = list(SUMMARY_KEY_COLUMNS)
    for m in METRICS:
        cols += [f"{m}_median", f"{m}_iqr"]
    for m in METRICS:
        cols += [f"{m}_ci_lo", f"{m}_ci_hi"]
    return cols


def runs_csv(rows: Sequence[dict]) -> str:
    """runs.csv: one row per run (``run_columns()``)."""
    return csv_table(run_columns(), rows)


# ---------------------------------------------------------------------------- summary
def median_iqr(values: Sequence[float]) -> tuple[float, float]:
    """Median and interquartile range (q75 − q25, numpy's linear percentiles), NaN ignored."""
    v = np.asarray(values, float)
    v = v[~np.isnan(v)]
    if v.size == 0:
        return float("nan"), float("nan")
    q25, q50, q75 = np.percentile(v, [25, 50, 75])
    return float(q50), float(q75 - q25)


def summarize(rows: Sequence[dict]) -> list[dict]:
    """One summary row per (method, density), in first-appearance order."""
    cells: dict[tuple[str, float], list[dict]] = {}
    for r in rows:
        cells.setdefault((r["method"], float(r["density"])), []).append(r)
    out = []
    for (method, density), rs in cells.items():
        row = {"method": method, "density": density, "n_runs": len(rs)}
        for m in METRICS:
            values = [r[m] for r in rs]
            row[f"{m}_median"], row[f"{m}_iqr"] = median_iqr(values)
            row[f"{m}_ci_lo"], row[f"{m}_ci_hi"] = median_ci(values)
        out.append(row)
    return out


def summary_csv(summary: Sequence[dict]) -> str:
    return csv_table(summary_columns(), summary)


def los_severity_rows(run_row: dict, events: np.ndarray) -> list[dict]:
    """los_severity.csv rows of one run: its keys (``method``, ``density``, ``checkpoint``,
    ``seed`` of ``run_row``) and each ``LOS_SEVERITY_DTYPE`` event of ``events`` ``[E]``."""
    if events.dtype != LOS_SEVERITY_DTYPE:
        raise ValueError("los_severity_rows needs a LOS_SEVERITY_DTYPE array")
    keys = {k: run_row[k] for k in LOS_SEVERITY_COLUMNS[:4]}
    return [{**keys, **{f: e[f].item() for f in LOS_SEVERITY_DTYPE.names}} for e in events]


def los_severity_csv(rows: Sequence[dict]) -> str:
    """los_severity.csv: one row per loss of separation (``LOS_SEVERITY_COLUMNS``)."""
    return csv_table(LOS_SEVERITY_COLUMNS, rows)


def _cell(value: float, iqr: float, digits: int = 1) -> str:
    if math.isnan(value):
        return "–"
    return f"{value:.{digits}f} ({iqr:.{digits}f})"


def _metric_cell(summary_row: dict, metric: str) -> str:
    return _cell(summary_row[f"{metric}_median"], summary_row[f"{metric}_iqr"],
                 METRICS[metric].digits)


def _ci_cell(summary_row: dict, metric: str) -> str:
    """``[lo, hi]`` of the metric's bootstrap interval (``–`` when NaN)."""
    lo, hi = summary_row[f"{metric}_ci_lo"], summary_row[f"{metric}_ci_hi"]
    if math.isnan(lo) or math.isnan(hi):
        return "–"
    d = METRICS[metric].digits
    return f"[{lo:.{d}f}, {hi:.{d}f}]"


def _header(metrics: Sequence[str]) -> str:
    return ("| Method | Traffic density | " + " | ".join(METRICS[m].header for m in metrics)
            + " |")


def _rule(metrics: Sequence[str]) -> str:
    return "|" + "---|" * (2 + len(metrics))


def _density_label(d: float) -> str:
    return f"{d:g} x"


def _day_length(seconds: float) -> str:
    """``86400`` → ``"24-hour"``, ``1800`` → ``"30-minute"``."""
    seconds = float(seconds)
    if seconds % 3600 == 0:
        return f"{seconds / 3600:g}-hour"
    if seconds % 60 == 0:
        return f"{seconds / 60:g}-minute"
    return f"{seconds:g}-second"


def summary_title(duration_s) -> str:
    """Title of summary.md from the evaluated day length(s) (``meta["duration_s"]``: one
    number, or a list of them for merged results)."""
    if duration_s is None:
        return "Evaluation: summary"
    values = sorted({float(d) for d in np.atleast_1d(np.asarray(duration_s, float))})
    if len(values) == 1:
        return f"{_day_length(values[0])} evaluation: summary"
    return f"Evaluation ({' and '.join(_day_length(d) for d in values)} days): summary"


def _cell_rows(summary: Sequence[dict], density: float, metrics: Sequence[str],
               cell=_metric_cell) -> list[str]:
    """One Markdown row per method at ``density``: its cells of ``metrics`` (``cell(row,
    metric)``: median (IQR) by default)."""
    return [f"| {s['method']} | {_density_label(density)} | "
            + " | ".join(cell(s, m) for m in metrics) + " |"
            for s in summary if float(s["density"]) == density]


def summary_markdown(summary: Sequence[dict], meta: dict) -> str:
    """The Table I layout, our cells beside the paper's, then the field's standard figures.

    The title states the evaluated day length, ``meta["duration_s"]``."""
    lines = [f"# {summary_title(meta.get('duration_s'))}", ""]
    lines += [f"- {k}: {v}" for k, v in meta.items()]
    lines += ["", "Median over the runs of each cell, interquartile range (q75 − q25) in brackets.",
              "Rows marked *paper* are the paper's Table I (Mollinga & van Hoof); see metrics.md "
              "for every definition and denominator.", "",
              "## Table I", "",
              _header(TABLE_I_METRICS), _rule(TABLE_I_METRICS)]
    densities = sorted({float(s["density"]) for s in summary})
    for d in densities:
        lines += _cell_rows(summary, d, TABLE_I_METRICS)
        for method in ("GCN", "GAT"):
            paper = PAPER_TABLE_I.get((method, d))
            if paper:
                cells = [f"{paper[m][0]:g} ({paper[m][1]:g})" for m in TABLE_I_METRICS]
                lines.append(f"| *paper {method}* | {_density_label(d)} | " + " | ".join(cells)
                             + " |")
    lines += ["", "## The solvable limit", "",
              "Potential conflicts (spawned pairs) solved, beside the share that any controller "
              "could solve (a pair is unsolvable when a member entered another aircraft's C2 in "
              "a way no action sequence could prevent; see metrics.md).", "",
              _header(SOLVABLE_TABLE_METRICS), _rule(SOLVABLE_TABLE_METRICS)]
    for d in densities:
        lines += _cell_rows(summary, d, SOLVABLE_TABLE_METRICS)
    lines += ["", "## Field metrics and traffic", "",
              _header(FIELD_TABLE_METRICS), _rule(FIELD_TABLE_METRICS)]
    for d in densities:
        lines += _cell_rows(summary, d, FIELD_TABLE_METRICS)
        if d in PAPER_TRAFFIC:
            mean, mx = PAPER_TRAFFIC[d]
            lines.append(f"| *paper* | {_density_label(d)} | – | – | – | – | – | {mean} | {mx} |")
    lines += ["", "## Separation safety", "",
              "Crashes, near mid-air collisions (NMAC: < 152.4 m horizontally and < 30.48 m "
              "vertically) and losses of separation per hour, and how close the losses of "
              "separation came (per run: the median and the worst of its events' minimum "
              "separation; every event in los_severity.csv).", "",
              _header(SAFETY_TABLE_METRICS), _rule(SAFETY_TABLE_METRICS)]
    for d in densities:
        lines += _cell_rows(summary, d, SAFETY_TABLE_METRICS)
    lines += ["", f"## {100 * BOOTSTRAP_LEVEL:g} % confidence intervals of the medians", "",
              f"Percentile bootstrap over the runs of each cell ({BOOTSTRAP_RESAMPLES} "
              "resamples, seeded; summary.csv has every metric's as `<metric>_ci_lo`, "
              "`<metric>_ci_hi`).", "",
              _header(CI_TABLE_METRICS), _rule(CI_TABLE_METRICS)]
    for d in densities:
        lines += _cell_rows(summary, d, CI_TABLE_METRICS, cell=_ci_cell)
    lines.append("")
    return "\n".join(lines)


_PREAMBLE = """# Metrics: definitions and denominators

Each run is one airspace flying one evaluation day (`traffic.mode=poisson`, `duration_s`,
17 280 decision steps for 24 h).  A (method, density) cell reports the median and the
interquartile range (q75 − q25, linear percentiles, NaN runs ignored) over its runs: 5
checkpoints × 5 evaluation seeds = 25 runs for a learned method, one run per seed for a baseline.
Every method flies identical traffic at a given seed (the airspace is seeded with the evaluation
seed only).

**Aircraft still airborne when the day ends ("truncated")** enter the pair-based and
event-based metrics with what happened to them before the end (conflicts solved, LoS, IPR, DEP,
aircraft counts), and are excluded from the per-flight metrics that need a finished flight
(delay, maneuvers, correct exits).  Aircraft scheduled to enter in the last step never enter.

**Nominal time** (delay): the same aircraft (entry point, heading, speed, altitude, desired
state) flown alone in the airspace by the nominal controller — greedy, one grid step per 5 s
toward the desired heading, then altitude, then speed, no avoidance.  All aircraft of a batch are
flown at once by a vectorised integrator that uses the core's own dynamics (one independent
airspace per aircraft); its crossing times equal the core's, tested.

**Minimum maneuvers**: |Δz|/100 m + |Δs|/5 m/s + |Δh|/5° between entry and desired state
(the nominal controller needs exactly that many actions).  `n_actions` counts the non-zero
actions applied to the aircraft while it was controllable (actions ignored because it was
uncontrollable do not count).

**Unsolvable potential conflicts** (the solvable limit): a loss of separation between two
aircraft is *unavoidable* when, at the first decision instant both were in the airspace (the
later one's entry), they were *trapped*: flying straight from there, at some decision instant
t0 + s·5 s their horizontal distance would be below R_C2 − 2·D(s) and their altitude difference
below H_C2 − 2·V(s), where V(s) = s·min(100 m, v_max·sin 7.5°·5 s) and D(s) bound how far any
action sequence of s steps can move one aircraft vertically and horizontally (turning ≤ 5° more
per step, speed ≤ 5 m/s more per step, the horizontal speed lost while climbing) — so every
controller is inside C2 then — and the loss began no later than that instant.  Only
s < 3 can qualify (two aircraft need 3 steps to climb/descend 600 m apart; a horizontal escape
from a head-on needs 9), so these are aircraft entering inside, or within 10 s of, another's
C2.  A spawned pair is unsolvable when a member had an unavoidable loss of separation.  The
bounds ignore the envelope and assume both aircraft controllable, so they only under-count: every
pair called unsolvable is.  Which pairs are trapped depends on where the controller has flown the
aircraft already present, so the solvable share differs a little between methods.

**Confidence intervals** (summary.csv `<metric>_ci_lo`, `<metric>_ci_hi`): the {level:g} %
percentile-bootstrap interval of the cell's median.  The runs of the cell (NaN runs ignored) are
resampled with replacement {resamples} times, the median of every resample is taken, and the
{lo:g} % and {hi:g} % percentiles (linear) of those medians are reported.  The resamples come from
a `numpy.random.default_rng` with a fixed seed, made afresh for every interval and drawn over the
sorted values, so the same runs always give the same interval (also after a merge).  It states
how much the median moves between seeds (and checkpoints), not the variation within one day; with
5 runs it is close to the range of the runs (the median of 5 resampled values is one of them).

**Separation along the flown track** (the LoS severity and NMAC metrics): the core keeps the state
at the decision instants only, 5 s apart, during which two aircraft closing head-on cover 2.5 km.
The evaluation therefore rebuilds every step of the pairs concerned from the core's own closed-form
motion (the commands the applied actions gave, the turn and climb phases) and samples it every
0.1 s, the crash check's resolution; the decision instants themselves are the core's states, and
the rebuilt step end is checked against them.  It reads the simulation and never changes it
(training and the default simulator fly bit for bit as without it).  An LoS event lasts from the
decision instant the pair is first found inside C2 (or enters the airspace inside it) to the first
one at which it is out of C2 again or an aircraft of it has left; its minimum separation is taken
over the samples inside C2 from the decision instant before the onset to the one that ends it.

**NMAC volume**: the standard one of collision-avoidance safety studies, horizontal separation
< 500 ft (152.4 m) and vertical separation < 100 ft (30.48 m).  It is not the simulator's crash
volume (3-D distance < 100 m, a sphere): the NMAC cylinder is wider (152.4 m against 100 m) and
flatter (30.48 m against 100 m), so a pass 120 m apart at one altitude is an NMAC and no crash,
and a crash with 50 m of vertical separation no NMAC.  An NMAC event is an entry into the volume,
found exactly on the straight 0.1 s segments between samples.

## runs.csv / summary.csv columns

"""


def metrics_markdown() -> str:
    """metrics.md: the preamble plus each metric's docstring."""
    parts = [_PREAMBLE.format(level=100 * BOOTSTRAP_LEVEL, resamples=BOOTSTRAP_RESAMPLES,
                              lo=50 * (1 - BOOTSTRAP_LEVEL), hi=50 * (1 + BOOTSTRAP_LEVEL))]
    for name, m in METRICS.items():
        parts.append(f"- **`{name}`** — " + " ".join(m.doc.split()) + "\n")
    parts.append("\nRaw counts per run in runs.csv: `n_spawned` (aircraft that entered), "
                 "`n_exited`, `n_crashed` (aircraft), `n_truncated` (airborne at the end), "
                 "`los_events`, `los_pairs` (distinct pairs that lost separation), "
                 "`predicted_pairs` (distinct pairs predicted to, CPA lookahead 300 s), "
                 "`unavoidable_los_events` (losses of separation no controller could avoid), "
                 "`nmac_events` (NMAC events).\n\n"
                 "summary.csv: `n_runs`, and `<metric>_median`, `<metric>_iqr` for every metric "
                 "above, then `<metric>_ci_lo`, `<metric>_ci_hi` (the bootstrap interval of the "
                 "median) for every metric.  The five Table I metrics are "
                 + ", ".join(f"`{m}`" for m in TABLE_I_METRICS) + ".\n\n"
                 "los_severity.csv: one row per loss of separation of every run: the run "
                 "(`method`, `density`, `checkpoint`, `seed`), the pair (`agent_i`, `agent_j`), "
                 "`onset_s` and `end_s` (the decision instants it began and ended; `nan`: still "
                 "inside C2 when the run ended), `min_sep_m` (smallest horizontal distance inside "
                 "C2, m) and `min_sep_norm` (smallest max(d_h/R_C2, |dz|/H_C2) inside C2).\n")
    return "".join(parts)


# ---------------------------------------------------------------------------- plots
def _savefig(fig, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    atomic_write_bytes(path, buf.getvalue())


def _wrap_label(name: str, width: int) -> str:
    """``name`` broken into lines of at most ``width`` characters after a ``-``, ``_``, ``+``
    or space where it can be (a longer piece stays whole): method names such as
    ``GAT-rl_goalhold_inside16m`` have no spaces, so a plain word wrap would not break them."""
    lines, line = [], ""
    for piece in re.findall(r"[^-_+ ]*[-_+ ]|[^-_+ ]+$", name):
        if line and len((line + piece).rstrip()) > width:
            lines.append(line.rstrip())
            line = ""
        line += piece
    return "\n".join([*lines, line.rstrip()])


def _declutter_xticks(fig, ax, names: Sequence[str]) -> None:
    """Where two neighbouring (wrapped) x tick labels still overlap (a piece longer than the
    wrap width), show ``names`` unwrapped on one line each, rotated, and make the figure
    taller by their height, so labels never print over each other."""
    fig.canvas.draw()
    boxes = [t.get_window_extent() for t in ax.get_xticklabels() if t.get_text()]
    if not any(a.x1 + 2 > b.x0 for a, b in zip(boxes, boxes[1:], strict=False)):
        return
    ax.set_xticklabels(names, rotation=30, ha="right", rotation_mode="anchor")
    fig.canvas.draw()
    tall = max(t.get_window_extent().height for t in ax.get_xticklabels()) / fig.dpi
    fig.set_figheight(fig.get_figheight() + max(0.0, tall - 0.5))


def box_plots(rows: Sequence[dict], out_dir: Path, metrics: Sequence[str] | None = None
              ) -> list[Path]:
    """``plots/box_<metric>.png``: one box per (method, density), grouped by method.

    The colour encodes the density (legend), the same for every box, median and outlier of that
    density; titles and axis labels are :data:`METRIC_LABELS`.  ``metrics``: the metrics to
    plot, in that order (default: every metric of ``METRICS``); an unknown name raises
    ``ValueError``.  Returns the paths written."""
    metrics = list(METRICS) if metrics is None else list(metrics)
    unknown = [m for m in metrics if m not in METRICS]
    if unknown:
        raise ValueError(f"unknown metrics {unknown}; valid: {list(METRICS)}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgb

    methods = list(dict.fromkeys(r["method"] for r in rows))
    densities = sorted({float(r["density"]) for r in rows})
    width = 0.8 / max(len(densities), 1)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    paths = []
    for metric in metrics:
        fig, ax = plt.subplots(figsize=(max(4.0, 1.4 * len(methods) + 1.5), 3.6))
        for k, d in enumerate(densities):
            data, pos = [], []
            for i, m in enumerate(methods):
                v = np.array([r[metric] for r in rows
                              if r["method"] == m and float(r["density"]) == d], float)
                v = v[~np.isnan(v)]
                if v.size:
                    data.append(v)
                    pos.append(i + (k - (len(densities) - 1) / 2) * width)
            if data:
                # Median and outliers in a dark shade of the box's own colour: matplotlib's
                # default orange median over a narrow box blends into a grey box.
                face = colors[k % len(colors)]
                dark = tuple(0.55 * c for c in to_rgb(face))
                ax.boxplot(data, positions=pos, widths=width * 0.85, patch_artist=True,
                           manage_ticks=False,
                           boxprops=dict(facecolor=face, edgecolor=dark, alpha=0.75),
                           medianprops=dict(color=dark, lw=2),
                           whiskerprops=dict(color=dark), capprops=dict(color=dark),
                           flierprops=dict(markeredgecolor=dark, markersize=4))
                ax.plot([], [], "s", color=face, label=f"{d:g}×")
        title, ylabel = METRIC_LABELS[metric]
        ax.set_xticks(range(len(methods)))
        # Wrapped to the 1.4-inch slot of each method (~14 characters at 10 pt) and the title
        # to the figure's width: long method names and titles would otherwise collide or be
        # cut off at the figure's edge.
        ax.set_xticklabels([_wrap_label(m, 14) for m in methods])
        ax.set_ylabel(ylabel)
        ax.set_title(textwrap.fill(title, int((fig.get_figwidth() - 1.0) * 72 / 7)))
        ax.legend(title="density", fontsize=8)
        ax.grid(axis="y", alpha=0.3)
        _declutter_xticks(fig, ax, methods)
        fig.tight_layout()
        path = out_dir / "plots" / f"box_{metric}.png"
        _savefig(fig, path)
        plt.close(fig)
        paths.append(path)
    return paths


def traffic_plot(panels: Sequence[tuple[str, np.ndarray, np.ndarray]], radius_m: float,
                 title: str, path: Path) -> Path:
    """``plots/traffic_hour.png``: tracks of all aircraft in a one-hour window, one panel per
    method; segments where the aircraft is inside another's C2 in red, crashes as black ×.

    ``panels``: ``(label, points [P, 5] (t, agent, x, y, in_c2), crash_xy [K, 2])``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    n = max(len(panels), 1)
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.4 * rows), squeeze=False)
    for ax in axes.flat:
        ax.set_visible(False)
    for ax, (label, pts, crash_xy) in zip(axes.flat, panels, strict=False):
        ax.set_visible(True)
        circle = plt.Circle((0, 0), radius_m / 1000, fill=False, color="0.5", lw=0.8)
        ax.add_patch(circle)
        n_conf = 0
        if pts.size:
            order = np.lexsort((pts[:, 0], pts[:, 1]))
            p = pts[order]
            same = p[1:, 1] == p[:-1, 1]
            seg = np.stack([p[:-1, 2:4], p[1:, 2:4]], axis=1)[same] / 1000.0
            conf = ((p[1:, 4] > 0) | (p[:-1, 4] > 0))[same]
            n_conf = int(np.unique(p[p[:, 4] > 0, 1]).size)
            ax.add_collection(LineCollection(seg[~conf], colors="tab:blue", linewidths=0.6,
                                             alpha=0.6))
            ax.add_collection(LineCollection(seg[conf], colors="tab:red", linewidths=1.4))
        if len(crash_xy):
            ax.plot(crash_xy[:, 0] / 1000, crash_xy[:, 1] / 1000, "kx", ms=7, mew=1.5)
        n_ac = int(np.unique(pts[:, 1]).size) if pts.size else 0
        # The method on its own line(s): after a long name the counts ran past the panel.
        ax.set_title(f"{_wrap_label(label, 48)}\n{n_ac} aircraft, {n_conf} in C2, "
                     f"{len(crash_xy)} aircraft crashed", fontsize=9)
        lim = radius_m / 1000 * 1.05
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.set_xlabel("x (km)")
        ax.set_ylabel("y (km)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)
    return path
