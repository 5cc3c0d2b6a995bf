"""Shared pieces of the benchmark sections: timing, machine description, result records.

Every figure is a :class:`Result`: a name, a value with its unit, the CPU time and wall time it
was measured over, the target and reference it is compared with, and the settings that produced
it.  Timings use both ``time.process_time`` (CPU time of this process — robust on a shared
machine) and ``time.perf_counter`` (wall time); rates are computed from CPU time unless a section
says otherwise, and the wall-time rate is recorded beside it.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runnable from a checkout that is not pip-installed
    sys.path.insert(0, str(ROOT))

#: docs/model.md §10 reference speeds, measured on a 2-core machine like ours.
BLUESKY_AIRCRAFT_STEPS_PER_S = 700.0          # BlueSky, 20 aircraft, 0.1 s step
BLUESKY_GYM_ENV_STEPS_PER_S = 230.0           # bluesky-gym SectorCREnv-v0

#: Targets printed beside the figures (the performance issue's numbers).
TARGETS = {
    "core_b64": (">=", 1_000_000.0, "aircraft-steps/s"),
    "core_day_b1": ("<=", 3.0, "s"),
    "pettingzoo": (">=", 3_000.0, "env steps/s"),
    "training": (">=", 50_000.0, "aircraft-steps/s"),
    "avoidance": (">=", 10_000.0, "aircraft-steps/s"),
    "eval_day_gat": ("<=", 5.0, "s"),
    "eval_cell_25": ("<=", 60.0, "s"),
    "planner_day": ("<=", 300.0, "s"),
}


@dataclasses.dataclass
class Result:
    """One benchmark figure."""

    section: str
    name: str
    value: float | None
    unit: str
    cpu_s: float | None = None
    wall_s: float | None = None
    value_wall: float | None = None       # the same figure computed from wall time
    target: str | None = None             # e.g. ">= 1000000"
    target_met: bool | None = None
    reference: str | None = None          # e.g. "1428x BlueSky (700 aircraft-steps/s)"
    note: str | None = None
    settings: dict[str, Any] = dataclasses.field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def machine() -> dict[str, Any]:
    """What every figure was measured on."""
    info: dict[str, Any] = {"cpu_count": os.cpu_count(), "python": platform.python_version(),
                            "platform": platform.platform(), "pid": os.getpid()}
    try:
        import numpy as np

        info["numpy"] = np.__version__
    except ImportError:  # pragma: no cover
        pass
    try:
        import torch

        info["torch"] = torch.__version__
        info["torch_threads"] = torch.get_num_threads()
        info["torch_interop_threads"] = torch.get_num_interop_threads()
    except ImportError:  # pragma: no cover
        info["torch"] = None
        info["torch_threads"] = None
    try:
        info["loadavg_1min"] = os.getloadavg()[0]
    except OSError:  # pragma: no cover
        pass
    return info


class Timer:
    """``with Timer() as t: ...`` then ``t.cpu``, ``t.wall`` (seconds)."""

    def __enter__(self) -> Timer:
        self._c0, self._w0 = time.process_time(), time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:
        self.cpu = time.process_time() - self._c0
        self.wall = time.perf_counter() - self._w0


def best_of(repeats: int, fn: Callable[[], tuple[float, float, Any]]) -> tuple[float, float, Any]:
    """Run ``fn() -> (cpu_s, wall_s, extra)`` ``repeats`` times; keep the run with the least CPU
    time (the least disturbed one on a shared machine) and report its wall time too."""
    best = None
    for _ in range(max(1, repeats)):
        out = fn()
        if best is None or out[0] < best[0]:
            best = out
    return best


def check_target(key: str, value: float | None) -> tuple[str | None, bool | None]:
    if key not in TARGETS or value is None:
        return None, None
    op, bound, unit = TARGETS[key]
    met = value >= bound if op == ">=" else value <= bound
    return f"{op} {bound:g} {unit}", met


def ratio_text(value: float | None, reference: float, what: str) -> str | None:
    if value is None:
        return None
    return f"{value / reference:,.0f}x {what}"


def skipped(section: str, name: str, why: str, settings: dict | None = None) -> Result:
    """A figure that could not be measured (a module not importable yet, …)."""
    return Result(section=section, name=name, value=None, unit="", note=f"skipped: {why}",
                  settings=settings or {})


def try_import(module: str) -> tuple[Any, str | None]:
    """``(module, None)`` or ``(None, "ImportError: …")``."""
    import importlib

    try:
        return importlib.import_module(module), None
    except Exception as exc:  # noqa: BLE001 - any failure to import means "not ready yet"
        return None, f"{type(exc).__name__}: {exc}"
