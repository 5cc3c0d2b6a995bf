"""A whole evaluation job: plan the (method, density) cells, fly them, write the result files.

Order of work (everything that can fail fast fails before any simulation and before anything is
written):

1. validate the config; refuse if ``out_dir`` already holds results (unless ``overwrite``);
2. find the checkpoints (every ``final.pt`` under ``sweep_dir`` plus ``checkpoints``) and load
   every one — a missing or corrupt file is reported, with all others, as an :class:`EvalError`;
3. per density: the no-resolution twins of DEP (``dep_twin``: ``noop`` by default) — taken
   from that baseline's runs when it is listed, else flown once; then each baseline (one
   batch of S = len(seeds) airspaces) and each learned cell (one batch of C × S airspaces,
   C checkpoints, via ``GroupedPolicy``);
4. write runs.csv, summary.csv, summary.md, metrics.md, los_severity.csv, plots/, timing.json.

Every cell is flown with the separation observer on (``fly(track_separation=True)``): the
severity of every loss of separation (los_severity.csv, the ``los_min_sep_*`` metrics) and the
NMAC events (``nmac_per_h``).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from marl_atc.baselines.hybrid import HybridPolicy, hybrid_method_name
from marl_atc.baselines.learned import GroupedPolicy, LearnedPolicy
from marl_atc.baselines.registry import BASELINES, load_learned_policy
from marl_atc.baselines.surveillance import with_surveillance
from marl_atc.sim.config import AirspaceConfig, WorldConfig
from marl_atc.sim.core import OUTCOME_CRASH

from . import report
from .config import TRAFFIC_PRESETS, EvalConfig
from .metrics import RunRecord, all_metrics
from .protocol import DAY_S, NominalCache, TrackLog, TwinCache, day_config, fly

__all__ = ["RESULT_FILES", "Cell", "EvalError", "find_checkpoints", "plan_cells",
           "run_evaluation"]

#: Files whose presence means "this out_dir already holds results".
RESULT_FILES = ("runs.csv", "summary.csv", "summary.md", "metrics.md")


class EvalError(Exception):
    """A problem with the job's inputs, reported before any work starts."""


@dataclass
class Loaded:
    path: Path
    policy: LearnedPolicy
    method: str
    density: float | None
    config: dict[str, Any]


@dataclass
class Cell:
    """One (method, density) cell: a baseline name, or learned checkpoints (flown behind the
    MVP safety filter when ``hybrid``)."""

    method: str
    density: float
    baseline: str | None = None
    checkpoints: list[Loaded] = field(default_factory=list)
    hybrid: bool = False


def find_checkpoints(cfg: EvalConfig) -> list[Path]:
    """``final.pt`` files under ``sweep_dir`` (sorted) followed by ``checkpoints``."""
    paths: list[Path] = []
    if cfg.sweep_dir:
        root = Path(cfg.sweep_dir)
        if not root.is_dir():
            raise EvalError(f"sweep_dir not found or not a directory: {root}")
        found = sorted(root.rglob("final.pt"))
        if not found:
            raise EvalError(f"no final.pt found under sweep_dir {root}")
        paths += found
    paths += [Path(p) for p in cfg.checkpoints]
    seen, unique = set(), []
    for p in paths:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def load_all(paths: list[Path], cfg: EvalConfig) -> list[Loaded]:
    """Load every checkpoint; raise one :class:`EvalError` listing every bad file."""
    loaded, errors = [], []
    for k, p in enumerate(paths):
        if not p.is_file():
            errors.append(f"checkpoint not found: {p}")
            continue
        try:
            policy, config = load_learned_policy(p, sample=cfg.sample, device=cfg.device, tag=k)
        except (FileNotFoundError, ValueError) as err:
            errors.append(f"cannot load checkpoint {p}: {err}")
            continue
        except Exception as err:  # anything else unreadable is a corrupt checkpoint too
            errors.append(f"cannot load checkpoint {p}: corrupt or not a marl_atc checkpoint "
                          f"({type(err).__name__}: {err})")
            continue
        density = config.get("density")
        loaded.append(Loaded(path=p, policy=policy, method=policy.name,
                             density=None if density is None else float(density), config=config))
    if len(errors) == 1:       # one line, as the CLI's other input errors
        raise EvalError(f"{errors[0]}; nothing was evaluated")
    if errors:                 # one line per bad file
        raise EvalError("checkpoint problem(s), nothing was evaluated:\n  " + "\n  ".join(errors))
    return loaded


def plan_cells(cfg: EvalConfig, loaded: list[Loaded], warn: Callable[[str], None] = print
               ) -> list[Cell]:
    """Cells per density: the listed baselines (the DEP twin's baseline first when listed),
    then the learned methods (sorted by name), each followed by its hybrid with the MVP safety
    filter when ``cfg.hybrid``.  A learned cell without 5 checkpoints is passed to ``warn`` as
    a ``warning:`` on the 24-hour day and as a ``note:`` on a shorter one."""
    densities = [float(d) for d in cfg.densities]
    by_method: dict[str, list[Loaded]] = {}
    for ck in loaded:
        by_method.setdefault(ck.method, []).append(ck)
    cells = []
    order = sorted(cfg.baselines, key=lambda b: b != cfg.dep_twin)
    for d in densities:
        cells += [Cell(method=b, density=d, baseline=b) for b in order]
        for method in sorted(by_method):
            cks = by_method[method]
            if cfg.learned_density == "checkpoint":
                cks = [c for c in cks if c.density is None or np.isclose(c.density, d)]
            if cks:
                cells.append(Cell(method=method, density=d, checkpoints=cks))
                if cfg.hybrid:
                    cells.append(Cell(method=hybrid_method_name(method), density=d,
                                      checkpoints=cks, hybrid=True))
    if cfg.learned_density == "checkpoint":
        for ck in loaded:
            if ck.density is not None and not any(np.isclose(ck.density, d) for d in densities):
                warn(f"warning: {ck.path} was trained for density {ck.density:g}, which is not "
                     f"in densities={densities}; it is not evaluated "
                     "(learned_density=all evaluates every checkpoint at every density)")
    # Five training seeds per cell is the 24-hour protocol's: on a shorter day (a demonstration
    # such as the quickstart, or a screen) the job is not the protocol anyway, and a warning
    # there would read as a fault, so it is a note.
    for c in cells:
        n = len(c.checkpoints)
        if n and n != 5:
            if cfg.duration_s >= DAY_S:
                warn(f"warning: cell ({c.method}, {c.density:g}x) has {n} checkpoint"
                     f"{'s' if n != 1 else ''} (the protocol expects 5)")
            else:
                warn(f"note: cell ({c.method}, {c.density:g}x) has {n} checkpoint"
                     f"{'s' if n != 1 else ''} (the 24-hour protocol uses 5 training seeds)")
    return cells


def _existing_results(out: Path) -> list[str]:
    return [f for f in RESULT_FILES if (out / f).exists()]


def _track_window(cfg: EvalConfig) -> tuple[float, float]:
    t0 = min(cfg.plot_hour * 3600.0, max(cfg.duration_s - 3600.0, 0.0))
    return t0, min(t0 + 3600.0, cfg.duration_s)


def run_evaluation(cfg: EvalConfig, log: Callable[[str], None] = print) -> Path:
    """Run the whole job (module docstring) and return ``out_dir``."""
    try:
        cfg.validate()
    except ValueError as err:
        raise EvalError(str(err)) from None
    out = Path(cfg.out_dir)
    existing = _existing_results(out)
    if existing and not cfg.overwrite:
        raise EvalError(f"out_dir {out} already holds results ({', '.join(existing)}); "
                        "choose another out_dir or pass overwrite=true")
    loaded = load_all(find_checkpoints(cfg), cfg)
    default_air = dataclasses.asdict(AirspaceConfig())
    for ck in loaded:
        air = (ck.config.get("sim") or {}).get("airspace")
        if isinstance(air, dict) and air != default_air:
            log(f"warning: {ck.path} was trained with a non-default airspace config; the "
                "evaluation day uses the default (docs/model.md) airspace for every method")
    cells = plan_cells(cfg, loaded, warn=log)

    import torch
    from tqdm import tqdm

    torch.set_num_threads(cfg.num_threads)
    seeds = [int(s) for s in cfg.seeds]
    twins = TwinCache(cfg.dep_twin)
    nominal_cache = NominalCache()
    rows: list[dict] = []
    severity_rows: list[dict] = []
    timing: list[dict] = []
    panels: list[tuple[str, np.ndarray, np.ndarray]] = []
    t_win = _track_window(cfg)
    pairs_1x = TRAFFIC_PRESETS[cfg.traffic_preset]
    total_start = time.perf_counter()
    for cell in cells:
        sim_cfg = day_config(cell.density, cfg.duration_s, pairs_per_day_at_1x=pairs_1x,
                             world=cfg.world)
        n_steps = sim_cfg.step_limit
        if cell.baseline is not None:
            policy = BASELINES[cell.baseline](mvp=cfg.mvp, planner=cfg.planner)
            air_seeds, ck_labels = seeds, [""] * len(seeds)
        else:
            c = len(cell.checkpoints)
            groups = [list(range(k * len(seeds), (k + 1) * len(seeds))) for k in range(c)]
            policy = GroupedPolicy([ck.policy for ck in cell.checkpoints], groups,
                                   name=cell.method)
            if cell.hybrid:
                policy = HybridPolicy(policy, cfg.mvp, name=cell.method)
            air_seeds = seeds * c
            ck_labels = [str(ck.path) for ck in cell.checkpoints for _ in seeds]
        with_surveillance(policy, cfg.surveillance)
        plot_this = cfg.plots and cell.density == float(cfg.densities[0])
        track = TrackLog(rows=[0], t0_s=t_win[0], t1_s=t_win[1]) if plot_this else None
        if cell.baseline != cfg.dep_twin and twins.missing(cell.density, seeds):
            with tqdm(total=n_steps, desc=f"{cfg.dep_twin} twin {cell.density:g}x", leave=False,
                      disable=not cfg.progress) as bar:
                twins.ensure(cell.density, seeds, sim_cfg, progress=bar.update)
        start = time.perf_counter()
        with tqdm(total=n_steps, desc=f"{cell.method} {cell.density:g}x (B={len(air_seeds)})",
                  disable=not cfg.progress) as bar:
            runs = fly(policy, sim_cfg, air_seeds, progress=bar.update, track=track,
                       nominal_cache=nominal_cache, track_separation=True)
        wall = time.perf_counter() - start
        if cell.baseline == cfg.dep_twin:
            twins.put(cell.density, seeds, runs)
        timing.append({"method": cell.method, "density": cell.density,
                       "n_airspaces": len(air_seeds), "n_steps": n_steps,
                       "wall_s": round(wall, 3)})
        log(f"{cell.method} {cell.density:g}x: {len(air_seeds)} runs in {wall:.1f} s")
        for run, seed, label in zip(runs, air_seeds, ck_labels, strict=True):
            metrics = all_metrics(run, twins.get(cell.density, seed))
            rows.append({"method": cell.method, "density": cell.density, "checkpoint": label,
                         "seed": seed, "duration_s": run.duration_s, **metrics})
            severity_rows += report.los_severity_rows(rows[-1], run.los_severity)
        if track is not None:
            panels.append((cell.method, track.array(0), _crashes_in(runs[0], t_win)))
    summary = report.summarize(rows)
    meta = {"seeds": seeds, "duration_s": cfg.duration_s, "densities": list(cfg.densities),
            "traffic_preset": f"{cfg.traffic_preset} ({pairs_1x:g} pairs/day at 1x)",
            "methods": list(dict.fromkeys(c.method for c in cells)),
            "learned policies": "sampled" if cfg.sample else "greedy (argmax)",
            "DEP reference (no-resolution twin)": cfg.dep_twin}
    if not cfg.world.ideal:
        meta["world"] = ", ".join(f"{k}={v}" for k, v in vars(cfg.world).items()
                                  if v != getattr(WorldConfig(), k))
    if not cfg.surveillance.exact:
        meta["surveillance (every controller)"] = ", ".join(
            f"{k}={v}" for k, v in vars(cfg.surveillance).items() if v)
    out.mkdir(parents=True, exist_ok=True)
    report.atomic_write_text(out / "runs.csv", report.runs_csv(rows))
    report.atomic_write_text(out / "summary.csv", report.summary_csv(summary))
    report.atomic_write_text(out / "summary.md", report.summary_markdown(summary, meta))
    report.atomic_write_text(out / "metrics.md", report.metrics_markdown())
    report.atomic_write_text(out / "los_severity.csv", report.los_severity_csv(severity_rows))
    if cfg.plots:
        report.box_plots(rows, out)
        h0, h1 = t_win[0] / 3600, t_win[1] / 3600
        report.traffic_plot(panels, AirspaceConfig().radius_m,
                            f"Traffic {h0:g}–{h1:g} h, seed {seeds[0]}, density "
                            f"{float(cfg.densities[0]):g}x (red: inside another aircraft's C2)",
                            out / "plots" / "traffic_hour.png")
    total = time.perf_counter() - total_start
    report.atomic_write_text(out / "timing.json", json.dumps(
        {"cells": timing, "total_wall_s": round(total, 3)}, indent=2) + "\n")
    log(f"wrote {out} ({len(rows)} runs, {len(summary)} cells, {total:.1f} s)")
    return out


def _crashes_in(run: RunRecord, window: tuple[float, float]) -> np.ndarray:
    rec = run.records
    sel = ((rec["outcome"] == OUTCOME_CRASH) & (rec["end_time_s"] >= window[0])
           & (rec["end_time_s"] <= window[1]))
    return np.stack([rec["end_x_m"][sel], rec["end_y_m"][sel]], axis=-1)
