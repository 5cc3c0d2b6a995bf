"""Helpers of the tests of the suite command lines: load an ``eval/`` script as a module, read
the CSV tables it writes."""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path
from types import ModuleType


def load_script(path: Path, name: str) -> ModuleType:
    """The script ``path`` (not a package module) imported under ``name``."""
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def read_csv(path: Path) -> list[dict[str, str]]:
    """The rows of the CSV file ``path``, as dicts of strings."""
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))
