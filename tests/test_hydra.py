"""Hydra configs: composition, schema checks at compose time, and a joblib sweep of tiny jobs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from marl_atc.baselines.checkpoint import load_checkpoint
from marl_atc.training.config import (
    TrainConfig,
    register_configs,
    train_config_from_dict,
    train_config_from_hydra,
)

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
#: conf/variant (the product recipes), then experiments/variant (the research rounds' variants,
#: on the search path of conf/train.yaml).
VARIANT_DIRS = (CONF / "variant", ROOT / "experiments" / "variant")
VARIANTS = sorted(p.stem for d in VARIANT_DIRS for p in d.glob("*.yaml"))
PRODUCT_VARIANTS = frozenset(p.stem for p in VARIANT_DIRS[0].glob("*.yaml"))


@pytest.fixture(scope="module", autouse=True)
def _schemas():
    register_configs()


def compose_train(*overrides: str) -> TrainConfig:
    """Compose as train/train.py does and convert with the same helper."""
    # run_dir interpolates ${hydra:runtime.output_dir}, which only a real Hydra run resolves.
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("train", overrides=["run_dir=/tmp/unused", *overrides])
    return train_config_from_hydra(cfg)


def compose_unchecked(*overrides: str) -> TrainConfig:
    """As :func:`compose_train`, without ``validate()``: a research variant's warm-start
    checkpoint (``training.init_from``) need not be in the checkout (each results folder's
    COMMANDS.md regenerates it)."""
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("train", overrides=["run_dir=/tmp/unused", *overrides])
    return train_config_from_dict(OmegaConf.to_container(cfg, resolve=True))


def test_defaults_compose_to_paper_settings():
    cfg = compose_train()
    assert isinstance(cfg, TrainConfig)
    cfg.validate()
    assert cfg.model.layer == "gat"
    t = cfg.training
    assert (t.algorithm, t.lr_actor, t.lr_critic, t.gamma, t.gae_lambda, t.entropy_coef,
            t.max_grad_norm, t.episodes) == ("a2c", 3e-4, 1e-3, 0.99, 0.95, 0.01, 0.5, 5000)
    assert cfg.sim.traffic.mode == "training"
    assert cfg.logger.backend == "csv"


def test_group_choices_and_density():
    cfg = compose_train("model=gcn", "density=1.5", "training=ppo", "logger=tensorboard")
    assert cfg.model.layer == "gcn"
    assert cfg.density == 1.5 and cfg.sim.traffic.density == 1.5
    assert cfg.training.algorithm == "ppo" and cfg.training.lr_actor == 3e-4
    assert cfg.logger.backend == "tensorboard"


@pytest.mark.parametrize("override, named", [
    ("trainig.lr_actor=1", "trainig.lr_actor"),
    ("model.layr=gat", "model.layr"),
    ("obs.n_intruder=2", "obs.n_intruder"),
    # The observation settings left the sim node: the old spelling fails by name.
    ("sim.n_intruders=2", "sim.n_intruders"),
])
def test_misspelt_key_fails_at_compose(override, named):
    with pytest.raises(ConfigCompositionException) as err:
        compose_train(override)
    assert named in str(err.value) + str(err.value.__cause__)


def test_appended_unknown_key_is_rejected():
    # `+key=` bypasses Hydra's struct check; the conversion to TrainConfig still names it.
    with pytest.raises(ValueError, match="lr_actr"):
        compose_train("+training.lr_actr=1")


def test_semantic_error_is_reported_before_training():
    with pytest.raises(ValueError, match="training.algorithm"):
        compose_train("training.algorithm=sac")


def test_obs_group_composes_to_an_obs_spec():
    """``obs.*`` sets the run's ObsSpec (the schema's frozen node is writable), validated on
    conversion with the bad value named."""
    from marl_atc.sim import ObsSpec

    assert compose_train().obs == ObsSpec()
    cfg = compose_train("obs.n_intruders=2", "obs.intruder_features=cpa",
                        "obs.cpa_lookahead_s=240")
    assert cfg.obs == ObsSpec(n_intruders=2, intruder_features="cpa", cpa_lookahead_s=240.0)
    assert cfg.sim.cpa_lookahead_s == 300.0                 # the core's horizon is its own
    assert compose_train("training=grid", "variant=dagger_cpa6_goal").obs == ObsSpec(
        n_intruders=6, intruder_features="cpa_goal")
    with pytest.raises(ValueError, match="obs.intruder_features.*fancy"):
        compose_train("obs.intruder_features=fancy")
    with pytest.raises(ValueError, match="obs.n_intruders.*-1"):
        compose_train("obs.n_intruders=-1")


@pytest.mark.parametrize("override", ["training.n_airspaces=abc", "seed=zero",
                                      "model.hidden_dims=[64,x]", "resume=maybe",
                                      "obs.n_intruders=abc"])
def test_wrong_type_fails_at_compose(override):
    with pytest.raises(ConfigCompositionException) as err:
        compose_train(override)
    assert override.split("=")[0] in str(err.value) + str(err.value.__cause__)


def test_joblib_sweep_of_two_tiny_jobs(tmp_path):
    sweep = tmp_path / "sweep"
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "HYDRA_FULL_ERROR": "1"}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "train" / "train.py"), "-m", "training=tiny",
         "training.max_updates=1", "model=gat,gcn", "hydra/launcher=parallel",
         "hydra.launcher.n_jobs=2", f"hydra.sweep.dir={sweep}", "logger.progress_bar=false"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]
    subdirs = sorted(p.name for p in sweep.iterdir() if p.is_dir())
    assert subdirs == ["model=gat,training.max_updates=1,training=tiny",
                       "model=gcn,training.max_updates=1,training=tiny"]
    for name, layer in zip(subdirs, ("gat", "gcn"), strict=True):
        state = load_checkpoint(sweep / name / "final.pt")
        assert state["config"]["model"]["layer"] == layer
        assert state["config"]["run_dir"] == str(sweep / name)
        assert (sweep / name / "train" / "scalars" / "loss_objective.csv").is_file()


@pytest.mark.parametrize("variant", VARIANTS)
def test_every_variant_composes_and_names_itself(variant):
    """Each "beat it" variant is a named config: it composes on the grid's training config, its
    label is its file name, and every value passes validation except the existence of a
    warm-start checkpoint.  A product recipe's (conf/variant) seed-0 warm start is in the
    checkout; a research variant's may not be (tests/test_experiments.py checks the error)."""
    cfg = compose_unchecked("training=grid", f"variant={variant}")
    assert cfg.variant == variant
    if cfg.training.init_from:
        seed0 = compose_unchecked("training=grid", f"variant={variant}",
                                  "seed=0").training.init_from
        assert "seed0" in seed0
        if variant in PRODUCT_VARIANTS:
            assert (ROOT / seed0).is_file(), f"conf/variant/{variant}.yaml: {seed0} missing"
        cfg.training.init_from = None
    cfg.validate()


def test_paper_variant_is_the_plain_config():
    assert compose_train("training=grid", "variant=paper") == compose_train("training=grid")


def test_reward_group_paper_is_the_default_and_safety_composes():
    """``reward=paper`` (the default) is RewardConfig(); ``reward=safety`` sets the safety
    terms, equal to what the reward ranking check loads; a variant still overrides on top."""
    from marl_atc.evaluation.reward_ranking import reward_config
    from marl_atc.task import RewardConfig

    assert compose_train().reward == RewardConfig()
    assert compose_train("reward=paper") == compose_train()
    cfg = compose_train("reward=safety")
    assert cfg.reward == reward_config("safety", conf_dir=CONF / "reward")
    assert cfg.reward.safety and cfg.reward.los_penalty < 0
    sep = compose_unchecked("reward=safety", "training=grid", "variant=dagger_cpa6_rl_sep")
    assert sep.reward.predicted_conflict_potential == 2.0
    assert sep.reward.predicted_penalty == cfg.reward.predicted_penalty


@pytest.mark.parametrize("override, named", [
    ("reward.los_penatly=-5", "los_penatly"),
    ("reward=safty", "safty"),
])
def test_reward_typo_fails_at_compose(override, named):
    with pytest.raises(ConfigCompositionException) as err:
        compose_train("reward=safety", override) if override.startswith("reward.") \
            else compose_train(override)
    assert named in str(err.value) + str(err.value.__cause__)


def test_reward_safety_wrong_sign_is_rejected():
    with pytest.raises(ValueError, match="los_penalty"):
        compose_train("reward=safety", "reward.los_penalty=100")


def test_variant_equals_the_overrides_of_its_exploratory_run():
    """dagger_cpa6 was first run with command-line overrides (results/variants/COMMANDS.md);
    the named config composes to the same settings."""
    named = compose_train("training=grid", "variant=dagger_cpa6")
    cli = compose_train(
        "training=grid", "training.max_updates=1", "training.critic_warmup_updates=1",
        "training.imitation.rounds=4", "training.imitation.steps_per_round=720",
        "training.imitation.epochs=6", "training.imitation.traffic=poisson",
        "training.imitation.episode_s=7200", "training.imitation.n_airspaces=8",
        "obs.intruder_features=cpa", "obs.n_intruders=6")
    cli.variant = named.variant
    assert named == cli


def _train_cli(cwd: Path, *overrides: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run([sys.executable, str(ROOT / "train" / "train.py"), *overrides],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


def _tree(root: Path) -> dict[str, tuple[bytes, int]]:
    return {str(p.relative_to(root)): (p.read_bytes(), p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("overrides, message", [
    (["+foo=1"], "error: unknown config keys at top level: ['foo']"),
    (["-m", "+foo=1", "seed=0,1", "hydra.sweep.dir=sweep"],
     "error: unknown config keys at top level: ['foo']"),
    (["training.algorithm=sac"], "error: training.algorithm must be one of ('a2c', 'ppo'), got "
                                 "'sac'"),
])
def test_cli_config_error_is_one_line_and_leaves_no_directory(tmp_path, overrides, message):
    proc = _train_cli(tmp_path, *overrides)
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert proc.stderr.strip() == message
    assert "Traceback" not in proc.stdout + proc.stderr
    assert list(tmp_path.iterdir()) == []          # no runs/<date>/<time>, no sweep dir


@pytest.mark.parametrize("where", ["hydra.run.dir", "run_dir"])
def test_cli_refuses_run_dir_with_last_pt_without_touching_it(tmp_path, where):
    run = tmp_path / "runs" / "x"
    (run / ".hydra").mkdir(parents=True)
    (run / "last.pt").write_bytes(b"checkpoint")
    (run / ".hydra" / "config.yaml").write_text("seed: 7\n")
    (run / "train.log").write_text("earlier run\n")
    before = _tree(tmp_path)
    proc = _train_cli(tmp_path, f"{where}=runs/x")
    assert proc.returncode == 2, proc.stderr[-3000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "last.pt exists" in lines[0]
    assert "resume=true" in lines[0]
    assert _tree(tmp_path) == before               # nothing written, nothing new
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["x"]


@pytest.mark.parametrize("name", VARIANTS)
def test_each_variant_is_named_after_its_file(name):
    # The name labels the method in every evaluation table; a variant file copied without
    # renaming its ``variant`` key would silently file its results under the parent's name.
    assert compose_unchecked(f"variant={name}").variant == name


def test_one_discount_factor_sets_the_shaping_gamma():
    cfg = compose_train("training.gamma=0.95")
    assert cfg.reward.gamma == cfg.training.gamma == 0.95
    cfg.validate()
    with pytest.raises(ValueError, match="reward.gamma"):
        compose_train("training.gamma=0.95", "reward.gamma=0.9").validate()
    assert not hasattr(cfg.sim, "reward")   # the reward is the task's, not the simulator's


def test_avoid_fast_batches_the_avoidance_recipe_differently_and_nothing_else():
    """``training=avoid_fast`` after ``variant=avoid_gat_free``: the variant's learning rate,
    anchor, reward, traffic, observation and warm start stay; only the batching and the
    budget counted in updates change."""
    import dataclasses

    committed = compose_train("variant=avoid_gat_free")
    fast = compose_train("variant=avoid_gat_free", "training=avoid_fast")
    fast.validate()
    t, c = fast.training, committed.training
    assert (t.n_airspaces, t.max_slots, t.ppo_epochs, t.ppo_minibatches) == (128, 64, 1, 8)
    assert (t.lr_actor, t.anchor_kl_coef) == (c.lr_actor, c.anchor_kl_coef) == (1e-4, 0.1)
    changed = {f.name for f in dataclasses.fields(t) if getattr(t, f.name) != getattr(c, f.name)}
    assert changed == {"n_airspaces", "max_slots", "ppo_epochs", "critic_warmup_updates",
                       "max_updates", "safety_eval"}
    assert (fast.sim, fast.obs, fast.model, fast.variant) == (committed.sim, committed.obs,
                                                              committed.model, "avoid_gat_free")


def test_world_group_ideal_is_the_default_and_presets_compose():
    """``world=ideal`` (the default) is WorldConfig(); ``world=latency2`` and
    ``world=noncompliant10`` set their option; a misspelt world key fails at compose time."""
    from marl_atc.sim.config import WorldConfig

    assert compose_train().sim.world == WorldConfig()
    assert compose_train("world=ideal") == compose_train()
    assert compose_train("world=latency2").sim.world == WorldConfig(command_delay_steps=2)
    assert compose_train("world=noncompliant10").sim.world == WorldConfig(
        noncompliant_fraction=0.1)
    cfg = compose_train("world=latency2", "sim.world.noncompliant_fraction=0.05")
    assert (cfg.sim.world.command_delay_steps, cfg.sim.world.noncompliant_fraction) == (2, 0.05)
    with pytest.raises(ConfigCompositionException) as err:
        compose_train("sim.world.comand_delay_steps=2")
    assert "comand_delay_steps" in str(err.value) + str(err.value.__cause__)
    with pytest.raises(ValueError, match="world.command_delay_steps"):
        compose_train("sim.world.command_delay_steps=-1")
