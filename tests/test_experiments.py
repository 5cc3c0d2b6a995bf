"""The product config and the experiment log beside it.

``conf/variant`` holds the recipes a user runs - the paper's, and the stages of the best recipe -
as flat files.  The research rounds' variants live in ``experiments/variant``, which
``conf/train.yaml`` puts on Hydra's search path after ``conf/`` (``hydra.searchpath``, an absolute
path given by the resolver that :func:`register_configs` defines), so ``variant=<name>`` finds
either, from any working directory and in the jobs of a sweep.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from marl_atc.baselines.checkpoint import load_checkpoint
from marl_atc.training.config import (
    EXPERIMENTS_DIR,
    TrainConfig,
    register_configs,
    train_config_from_dict,
    train_config_from_hydra,
)

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
PRODUCT = CONF / "variant"
EXPERIMENTS = ROOT / "experiments" / "variant"
#: At most this many recipes in conf/variant, and no variant chain deeper than this (a file
#: that extends another counts 2).
MAX_PRODUCT_FILES = 8
MAX_CHAIN = 2


@pytest.fixture(scope="module", autouse=True)
def _schemas():
    register_configs()


def compose_yaml(*overrides: str) -> str:
    """The composed config as YAML, unresolved and unchecked."""
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return OmegaConf.to_yaml(compose("train", overrides=["run_dir=/tmp/unused", *overrides]))


def compose_train(*overrides: str) -> TrainConfig:
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("train", overrides=["run_dir=/tmp/unused", *overrides])
    return train_config_from_hydra(cfg)


def compose_unchecked(*overrides: str) -> TrainConfig:
    """As :func:`compose_train`, without ``validate()`` (a missing warm start passes)."""
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("train", overrides=["run_dir=/tmp/unused", *overrides])
    return train_config_from_dict(OmegaConf.to_container(cfg, resolve=True))


def _names(folder: Path) -> list[str]:
    return sorted(p.stem for p in folder.glob("*.yaml"))


def _find(name: str) -> Path:
    """The file ``variant=<name>`` loads: conf/variant first, as on Hydra's search path."""
    return next(p for d in (PRODUCT, EXPERIMENTS) if (p := d / f"{name}.yaml").is_file())


def _extends(path: Path) -> list[Path]:
    """The variants a variant file extends (plain names in its defaults list; ``override
    /group: option`` entries choose group options and are not variants)."""
    data = OmegaConf.to_container(OmegaConf.load(path), resolve=False) or {}
    return [_find(entry) for entry in data.get("defaults", [])
            if isinstance(entry, str) and entry != "_self_"]


def _chain(path: Path) -> int:
    return 1 + max((_chain(parent) for parent in _extends(path)), default=0)


def test_train_config_searches_experiments_after_conf():
    assert EXPERIMENTS_DIR == ROOT / "experiments" and EXPERIMENTS.is_dir()
    train = OmegaConf.load(CONF / "train.yaml")
    assert OmegaConf.to_container(train.hydra.searchpath, resolve=False) == [
        "file://${marl_atc.experiments_dir:}"]


def test_conf_variant_holds_only_the_product():
    product, experiments = _names(PRODUCT), _names(EXPERIMENTS)
    assert "paper" in product and len(product) <= MAX_PRODUCT_FILES, product
    # conf/ comes first on the search path: a name in both would hide the experiment's file.
    assert not set(product) & set(experiments)


@pytest.mark.parametrize("name", _names(PRODUCT))
def test_product_variants_are_flat(name):
    """A product recipe reads at most one other file of its group, and that one is a product
    recipe too: nothing in experiments/ changes what a user runs."""
    path = PRODUCT / f"{name}.yaml"
    assert _chain(path) <= MAX_CHAIN, f"{path.relative_to(ROOT)}: chain of {_chain(path)} files"
    assert all(parent.parent == PRODUCT for parent in _extends(path))


@pytest.mark.parametrize("name", _names(EXPERIMENTS))
def test_every_experiment_variant_composes_from_any_working_directory(name, tmp_path,
                                                                      monkeypatch):
    """The search path is absolute: the same config from the checkout and from elsewhere (a
    warm start's checkpoint path stays relative to the working directory, as before)."""
    monkeypatch.chdir(ROOT)
    here = compose_yaml(f"variant={name}")
    assert f"variant: {name}\n" in here
    monkeypatch.chdir(tmp_path)
    assert compose_yaml(f"variant={name}") == here


@pytest.mark.parametrize("training", [None, "grid", "avoid_fast"])
@pytest.mark.parametrize("product, research, overrides", [
    ("distil_goalhold_inside8", "distil_goalhold_dense8",
     ["training.imitation.expert=mvp_goalhold_inside", "obs.exit_time=true"]),
    ("rl_goalhold_inside16m", "rl_goalhold_inside10m", ["training.max_updates=240"]),
])
def test_flat_product_stage_equals_the_research_variant_it_extended(product, research,
                                                                    overrides, training):
    """The best recipe's stages were flattened from the research chains of round 8
    (docs/variants.md): each composes to the variant it extended plus its own few lines."""
    group = [f"training={training}"] if training else []
    flat = compose_train(*group, f"variant={product}")
    chain = compose_train(*group, f"variant={research}", *overrides)
    chain.variant = product
    assert flat == chain


def test_sweep_jobs_find_experiment_variants(tmp_path):
    """A joblib sweep of two research variants started outside the checkout: each worker
    composes its job (the resolver travels with Hydra's singletons) and trains it."""
    sweep = tmp_path / "sweep"
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "HYDRA_FULL_ERROR": "1"}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "train" / "train.py"), "-m",
         "variant=ft_k2_cp10,dagger_cpa4_rl", "training=tiny", "training.init_from=null",
         "training.max_updates=1", "hydra/launcher=parallel", "hydra.launcher.n_jobs=2",
         f"hydra.sweep.dir={sweep}", "logger.progress_bar=false"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    subdir = "training.init_from=null,training.max_updates=1,training=tiny,variant="
    for variant, n_intruders in (("ft_k2_cp10", 2), ("dagger_cpa4_rl", 4)):
        config = load_checkpoint(sweep / f"{subdir}{variant}" / "final.pt")["config"]
        assert (config["variant"], config["obs"]["n_intruders"]) == (variant, n_intruders)


def _warm_starts() -> dict[str, str]:
    """``{research variant: its seed-0 training.init_from}`` for those that warm-start."""
    found = {name: compose_unchecked(f"variant={name}", "seed=0").training.init_from
             for name in _names(EXPERIMENTS)}
    return {name: path for name, path in found.items() if path}


def test_research_warm_start_not_in_the_checkout_is_named_and_regenerable(monkeypatch):
    """Only the checkpoints of the README's headline rows, the tests, the benchmarks and the
    product recipes are tracked; a research variant's warm start may be missing.  Validation
    (which train/train.py runs before anything is written) then names the missing file, and
    the results folder that holds it has the COMMANDS.md that regenerates it."""
    monkeypatch.chdir(ROOT)          # init_from is relative to the working directory
    starts = _warm_starts()
    assert starts
    for name, path in starts.items():
        folder = ROOT / Path(path).parent
        if folder.name == "checkpoints":
            folder = folder.parent
        if folder.parent.name == "screens":
            folder = folder.parent.parent
        assert (folder / "COMMANDS.md").is_file(), f"{name}: {path}: no COMMANDS.md in {folder}"
        # A seed that was never trained stands for a checkpoint that is not in the checkout.
        cfg = compose_unchecked(f"variant={name}", "seed=99")
        with pytest.raises(ValueError, match="training.init_from: checkpoint not found") as err:
            cfg.validate()
        assert cfg.training.init_from in str(err.value) and "seed99" in str(err.value)


def test_research_checkpoint_experts_are_regenerable():
    """A research variant that distils a trained policy (training.imitation.expert = a .pt)
    names a file in a results folder whose COMMANDS.md regenerates it, as warm starts do."""
    experts = {name: compose_unchecked(f"variant={name}", "seed=0").training.imitation
               for name in _names(EXPERIMENTS)}
    paths = {n: im.expert for n, im in experts.items() if im.rounds and im.expert_is_checkpoint}
    assert paths
    for name, path in paths.items():
        folder = ROOT / Path(path).parent
        folder = folder.parent if folder.name == "checkpoints" else folder
        assert (folder / "COMMANDS.md").is_file(), f"{name}: {path}: no COMMANDS.md in {folder}"


def test_training_start_with_a_missing_warm_start_fails_with_one_line(tmp_path):
    """train/train.py of a research variant whose warm-start checkpoint is absent: exit status
    2, one ``error:`` line naming the file, no traceback, nothing written."""
    starts = _warm_starts()
    missing = [(name, path) for name, path in starts.items() if not (ROOT / path).is_file()]
    name, path = missing[0] if missing else (next(iter(starts)), None)
    seed = "seed=0" if missing else "seed=99"
    path = path or compose_unchecked(f"variant={name}", seed).training.init_from
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    env.pop("HYDRA_FULL_ERROR", None)
    proc = subprocess.run([sys.executable, str(ROOT / "train" / "train.py"), f"variant={name}",
                           seed, "training=tiny", f"hydra.run.dir={tmp_path / 'run'}"],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr[-3000:]
    lines = proc.stderr.strip().splitlines()
    assert lines == [f"error: training.init_from: checkpoint not found: {path!r}"], lines
    assert "Traceback" not in proc.stdout + proc.stderr
    assert list(tmp_path.iterdir()) == []
