"""Start-up checks of the training CLI (``train/train.py``), run before anything is written.

A start that cannot succeed - a config that does not convert to a valid ``TrainConfig`` (e.g. a key
appended with ``+foo=1``), or a ``run_dir`` that already holds ``last.pt`` without
``resume=true`` - ends with one line ``error: ...`` on stderr and exit status 2, like the
evaluation CLI's input errors, and leaves no run directory behind:

* a single run is checked by :class:`StartCheck`, a Hydra callback (``hydra.callbacks`` in
  ``conf/train.yaml``) whose ``on_run_start`` runs before Hydra creates the job's output
  directory, so neither a new directory appears nor an existing run's ``.hydra/`` is rewritten;
* a sweep (``-m``) is checked for keys the schema lacks before the sweeper writes anything
  (:meth:`StartCheck.on_multirun_start`; values are checked per job, since a swept key still has
  its default there); each job is then checked inside the task (:func:`check_or_exit`).  Hydra has
  made the job's directory by then, and :func:`check_or_exit` removes it when it holds only Hydra's
  own files (a job running beside a failing one may still leave its directory).
"""

from __future__ import annotations

import copy
import os
import shutil
import sys
from pathlib import Path
from typing import Any, NoReturn

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf, open_dict, read_write

from marl_atc.training.config import TrainConfig, train_config_from_dict, train_config_from_hydra

__all__ = ["StartCheck", "check_fresh_start", "check_or_exit"]

LAST = "last.pt"   # the resume checkpoint of a run directory (marl_atc.training.trainer.LAST)
_HYDRA_FILES = {"config.yaml", "hydra.yaml", "overrides.yaml"}


def check_fresh_start(cfg: TrainConfig) -> None:
    """Raise ``FileExistsError`` when ``cfg.run_dir`` holds ``last.pt`` and ``resume`` is off
    (the same check, and message, as the trainer's)."""
    last = Path(cfg.run_dir) / LAST
    if last.exists() and not cfg.resume:
        raise FileExistsError(f"{last} exists: pass resume=true to continue that run, or choose "
                              "another run_dir")


def _fail(err: Exception) -> NoReturn:
    print(f"error: {err}", file=sys.stderr)
    sys.exit(2)


def _checked(task_cfg: DictConfig) -> TrainConfig:
    config = train_config_from_hydra(task_cfg)
    check_fresh_start(config)
    return config


def _only_hydra_files(job_dir: Path) -> bool:
    """True when ``job_dir`` holds nothing but what Hydra wrote at job start (``.hydra/`` and an
    empty ``<job>.log``): a directory that this start created."""
    for entry in job_dir.iterdir():
        if entry.name == ".hydra" and entry.is_dir():
            if not {p.name for p in entry.iterdir()} <= _HYDRA_FILES:
                return False
        elif not (entry.suffix == ".log" and entry.is_file() and entry.stat().st_size == 0):
            return False
    return True


def check_or_exit(task_cfg: DictConfig) -> TrainConfig:
    """The validated ``TrainConfig`` of a job; on an input error, remove the job's directory if
    this start created it, print ``error: ...`` and exit with status 2."""
    try:
        return _checked(task_cfg)
    except (ValueError, FileExistsError) as err:
        from hydra.core.hydra_config import HydraConfig

        if HydraConfig.initialized():
            job_dir = Path(HydraConfig.get().runtime.output_dir)
            if job_dir.is_dir() and _only_hydra_files(job_dir):
                shutil.rmtree(job_dir)
        _fail(err)


class StartCheck(Callback):
    """Validate a run's config before Hydra creates (or writes into) its output directory.

    ``run_dir`` defaults to ``${hydra:runtime.output_dir}``, which Hydra fills in only when the
    job starts; the check resolves it from ``hydra.run.dir`` the same way.
    """

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        from hydra.core.hydra_config import HydraConfig

        cfg = copy.deepcopy(config)
        with read_write(cfg.hydra.runtime), open_dict(cfg.hydra.runtime):
            cfg.hydra.runtime.output_dir = os.path.abspath(str(OmegaConf.select(cfg,
                                                                                 "hydra.run.dir")))
        task_cfg = copy.deepcopy(cfg)
        with read_write(task_cfg), open_dict(task_cfg):
            del task_cfg["hydra"]
        instance = HydraConfig.instance()
        saved = instance.cfg
        instance.set_config(cfg)
        try:
            _checked(task_cfg)
        except (ValueError, FileExistsError) as err:
            _fail(err)
        finally:
            instance.cfg = saved

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        task_cfg = copy.deepcopy(config)
        with read_write(task_cfg), open_dict(task_cfg):
            del task_cfg["hydra"]
        try:   # structure only: unresolved, not validated (swept keys hold their defaults here)
            train_config_from_dict(OmegaConf.to_container(task_cfg, resolve=False))
        except ValueError as err:
            _fail(err)
