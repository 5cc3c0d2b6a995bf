"""What the suite command lines (``eval/encounter_suite.py``, ``eval/stress.py``) share: the
default controllers, their table names, building them with a one-line error, refusing to
overwrite, and the CSV text of their tables."""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from marl_atc.baselines import BASELINES, make_policy

__all__ = ["DEFAULT_CONTROLLERS", "controller_label", "csv_text", "existing_outputs",
           "make_controllers"]

#: The rules and the round-8 learned policy, a suite's default controllers.
DEFAULT_CONTROLLERS = ("nominal", "mvp", "mvp_goalhold_inside",
                       "results/learned-control/checkpoints/gat-rl_goalhold_inside16m_seed0.pt")


def controller_label(spec: str) -> str:
    """Table name of a controller: a baseline's name, a checkpoint's file stem."""
    return spec if spec in BASELINES else Path(spec).stem


def make_controllers(specs: Sequence[str]) -> list[tuple[str, str, Any]]:
    """``(label, spec, policy)`` of each controller spec (a baseline name or a checkpoint path).

    Raises:
        ValueError: naming the spec, for an unknown name or a missing or corrupt checkpoint.
    """
    out = []
    for spec in specs:
        try:
            out.append((controller_label(spec), spec, make_policy(spec)))
        except (ValueError, FileNotFoundError, OSError) as err:
            raise ValueError(f"controller {spec!r}: {err}") from err
    return out


def existing_outputs(out: Path, files: Sequence[str]) -> list[Path]:
    """The files of ``files`` already in ``out`` (a run refuses them without ``--overwrite``)."""
    return [out / f for f in files if (out / f).exists()]


def csv_text(rows: Sequence[dict], columns: Sequence[str]) -> str:
    """The CSV text of ``rows`` (floats with 4 decimals), header ``columns``."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in row.items()})
    return buf.getvalue()
