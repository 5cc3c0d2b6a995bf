"""Typed configuration of a training job, and its registration as Hydra structured configs.

The dataclasses are plain: library code receives a ``TrainConfig`` object and never sees Hydra.
Only :func:`register_configs` touches Hydra (imported lazily), storing the dataclasses in the
ConfigStore as schemas, so a misspelt key (``trainig.lr_actor=1``) or a wrong type
(``training.n_airspaces=abc``) fails when the config is composed, not hours into a run.

Traffic and density: by default training uses the paper's §V.C training traffic
(``sim.traffic.mode = "training"``: ≤ 10 aircraft at once, 30 per episode), whatever ``density``
says; ``traffic=poisson_mixed`` trains on one-hour Poisson episodes of mixed density instead.
The top-level ``density`` names the evaluation day the run belongs to: it is stored in every
checkpoint, so that the evaluation of a (model, density) grid cell runs the 24-hour day at the
density the cell was trained for.  It is a plain key (no ``density/`` config group: a key must
not share its name with a group folder).

Observation settings: ``obs`` (:class:`marl_atc.sim.obs_spec.ObsSpec`, Hydra ``obs.n_intruders=2
obs.intruder_features=cpa``) - what the actor sees, stored in every checkpoint as
``config["obs"]``; ``sim`` configures the simulator only.
"""

from __future__ import annotations

import math
import typing
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

from marl_atc.models.config import ModelConfig
from marl_atc.sim.config import SimConfig
from marl_atc.sim.obs_spec import ObsSpec
from marl_atc.sim.traffic import TRAFFIC_MODES
from marl_atc.task.config import RewardConfig, TaskConfig

__all__ = [
    "ALGORITHMS",
    "COLLECTOR_BACKENDS",
    "LOGGER_BACKENDS",
    "EXPERIMENTS_DIR",
    "ImitationConfig",
    "LoggerConfig",
    "SafetyEvalConfig",
    "TrainConfig",
    "TrainingConfig",
    "config_to_dict",
    "register_configs",
    "train_config_from_dict",
    "train_config_from_hydra",
]

ALGORITHMS = ("a2c", "ppo")
COLLECTOR_BACKENDS = ("sync", "ray")
LOGGER_BACKENDS = ("csv", "tensorboard", "wandb", "none")
CRITIC_LOSSES = ("l1", "l2", "smooth_l1")
VALUE_PASSES = ("shared", "torchrl")
#: Traffic a training run may use (the modes marked ``trainable``): the paper's §V.C scenario
#: (default), or fixed-length episodes of Poisson traffic (``conf/traffic/poisson_mixed.yaml``).
TRAINING_TRAFFIC = tuple(name for name, mode in TRAFFIC_MODES.items() if mode.trainable)


def _require(cond: bool, message: str) -> None:
    if not cond:
        raise ValueError(message)


def _positive_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value > 0


@dataclass
class ImitationConfig:
    """DAgger warm start from an expert before RL (``marl_atc.training.imitation``): a
    baseline by name, or a trained policy's checkpoint (``.pt``); ``rounds = 0`` (the default)
    skips it."""

    rounds: int = 0
    expert: str = "mvp"
    steps_per_round: int = 500     # decision steps of the B training airspaces per round
    explore_eps: float = 0.1       # share of executed actions replaced at random
    epochs: int = 4                # passes over the aggregated data after each round
    minibatch_steps: int = 64      # airspace-steps per minibatch
    lr: float = 1e-3
    # Where the data comes from: "training" = the run's own training scenario (sim.traffic);
    # "poisson" = evaluation-like Poisson traffic at ``density`` in episodes of ``episode_s``
    # (other seeds than any evaluation), which is denser than the training scenario.
    traffic: str = "training"
    density: float = 1.0
    episode_s: float = 3600.0
    n_airspaces: int | None = None  # None: training.n_airspaces
    # Loss weight of samples where the expert's action differs from the nominal controller's
    # (conflict resolution: ~15 % of the samples, the ones that matter for safety).
    avoidance_weight: float = 1.0
    # Loss weight, on top, of the samples where a planner expert overrode its base rule
    # (``imitation.OVERRIDE_KEY``: well under 1 % of the samples, the ones that go beyond it).
    override_weight: float = 1.0

    @property
    def expert_is_checkpoint(self) -> bool:
        """A trained policy as the expert (policy distillation, e.g. of an ensemble), flown
        greedily through ``make_policy``; its file is checked with ``training.init_from``."""
        return isinstance(self.expert, str) and self.expert.endswith(".pt")

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        from marl_atc.baselines import BASELINES

        _require(self.traffic in ("training", "poisson"),
                 f"training.imitation.traffic must be 'training' or 'poisson', got "
                 f"{self.traffic!r}")
        _require(math.isfinite(self.density) and self.density > 0,
                 f"training.imitation.density must be positive, got {self.density!r}")
        _require(math.isfinite(self.avoidance_weight) and self.avoidance_weight > 0,
                 f"training.imitation.avoidance_weight must be positive, got "
                 f"{self.avoidance_weight!r}")
        _require(math.isfinite(self.override_weight) and self.override_weight > 0,
                 f"training.imitation.override_weight must be positive, got "
                 f"{self.override_weight!r}")
        _require(math.isfinite(self.episode_s) and self.episode_s > 0,
                 f"training.imitation.episode_s must be positive, got {self.episode_s!r}")
        _require(self.n_airspaces is None or _positive_int(self.n_airspaces),
                 f"training.imitation.n_airspaces must be a positive integer or null, got "
                 f"{self.n_airspaces!r}")

        _require(isinstance(self.rounds, int) and self.rounds >= 0,
                 f"training.imitation.rounds must be an integer >= 0, got {self.rounds!r}")
        _require(self.expert in BASELINES or self.expert_is_checkpoint,
                 f"training.imitation.expert must be one of {sorted(BASELINES)} or a "
                 f"checkpoint path ending in .pt, got {self.expert!r}")
        for name in ("steps_per_round", "epochs", "minibatch_steps"):
            _require(_positive_int(getattr(self, name)), f"training.imitation.{name} must be a "
                     f"positive integer, got {getattr(self, name)!r}")
        _require(0.0 <= self.explore_eps <= 1.0,
                 f"training.imitation.explore_eps must be in [0, 1], got {self.explore_eps!r}")
        _require(math.isfinite(self.lr) and self.lr > 0,
                 f"training.imitation.lr must be a positive number, got {self.lr!r}")


@dataclass
class SafetyEvalConfig:
    """Periodic safety evaluation during training (:mod:`marl_atc.training.safety_eval`);
    ``every = 0`` (default) turns it off."""

    every: int = 0
    hours: float = 1.0
    density: float = 1.0
    n_seeds: int = 2
    seed_base: int = 1_000_000

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        if not (isinstance(self.every, int) and self.every >= 0):
            raise ValueError(f"training.safety_eval.every must be an integer >= 0, got "
                             f"{self.every!r}")
        for name in ("hours", "density"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"training.safety_eval.{name} must be positive, got {value!r}")
        if not (isinstance(self.n_seeds, int) and self.n_seeds > 0):
            raise ValueError(f"training.safety_eval.n_seeds must be a positive integer, got "
                             f"{self.n_seeds!r}")


@dataclass
class TrainingConfig:
    """Optimisation and data-collection settings (docs/model.md §7; A2C is the paper's algorithm).

    One update consumes ``n_airspaces × steps_per_batch`` airspace-steps (every present aircraft
    in them is a sample).  The budget is ``episodes`` finished airspace episodes (paper: 5000);
    ``max_updates`` and ``max_wall_time_s`` (when set) stop earlier, e.g. for tests, throughput
    measurements or a cluster's time limit (resume continues from there).
    """

    algorithm: str = "a2c"
    n_airspaces: int = 16
    steps_per_batch: int = 32
    # Fixed slot count per airspace for the TorchRL env (None: the env's own default).
    max_slots: int | None = None
    episodes: int = 5000
    max_updates: int | None = None
    # Stop (and write final.pt) once this much training wall time has accumulated (None: no cap).
    max_wall_time_s: float | None = None
    lr_actor: float = 3e-4
    lr_critic: float = 1e-3
    gamma: float = 0.99
    gae_lambda: float = 0.95
    entropy_coef: float = 0.01
    critic_coef: float = 1.0
    critic_loss: str = "smooth_l1"
    # Choice: actor and critic gradients are clipped separately, each to this norm, so the large
    # value errors of crash rewards (-100) cannot swamp the policy gradient in a joint norm.
    max_grad_norm: float = 0.5
    # Masked standardisation of advantages over present aircraft (done by us, see losses.py).
    normalize_advantage: bool = True
    # Multiplies env rewards before GAE/critic (1.0 = the paper's rewards; logs stay unscaled).
    reward_scale: float = 1.0
    # Where GAE's values come from. "shared": one critic pass over the batch's states, each
    # state once (V(s_{t+1}) of a step is V of the next step's root state unless the airspace
    # ended in between), on the present aircraft only.  "torchrl": TorchRL's GAE calls the
    # critic itself on root and next states (twice the work, padded slots, under torch.vmap
    # unless deactivate_vmap).  Same values up to float rounding.
    value_pass: str = "shared"
    deactivate_vmap: bool = False
    # PPO only.
    ppo_epochs: int = 4
    ppo_minibatches: int = 4
    clip_epsilon: float = 0.2
    # Data collection: "sync" = one in-process collector over the batched env; "ray" = TorchRL's
    # Ray collector (needs `pip install -e .[ray]`), ``num_collectors`` workers, synchronous.
    collector_backend: str = "sync"
    num_collectors: int = 1
    # Warm start: a checkpoint whose actor (and critic, when it has one) initialise a new run;
    # the optimiser and counters start fresh.  Lets a variant fine-tune a trained policy under a
    # changed reward or traffic (a curriculum stage) instead of relearning goal-seeking.
    init_from: str | None = None
    # Imitation (DAgger) phase before RL; see ImitationConfig.
    imitation: ImitationConfig = field(default_factory=ImitationConfig)
    # RL updates at the start during which only the critic learns (the actor's lr is 0), so a
    # warm-started actor is not pushed around by a critic that has not fitted its values yet.
    critic_warmup_updates: int = 0
    # Regulariser toward the policy RL starts from (after the imitation phase or init_from):
    # loss += coef · KL(π_start ‖ π_θ), mean over present aircraft, so RL under a new reward
    # improves on an imitated expert instead of forgetting it.  0 = off.
    anchor_kl_coef: float = 0.0
    # Every ``safety_eval.every`` updates: LoS/h, % solved, correct exits of a short greedy
    # evaluation on seeds the final evaluation never uses, logged as safety/<metric>.
    safety_eval: SafetyEvalConfig = field(default_factory=SafetyEvalConfig)

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        self.imitation.validate()
        self.safety_eval.validate()
        _require(isinstance(self.critic_warmup_updates, int) and self.critic_warmup_updates >= 0,
                 f"training.critic_warmup_updates must be an integer >= 0, got "
                 f"{self.critic_warmup_updates!r}")
        _require(self.init_from is None or Path(self.init_from).is_file(),
                 f"training.init_from: checkpoint not found: {self.init_from!r}")
        _require(self.imitation.rounds == 0 or not self.imitation.expert_is_checkpoint
                 or Path(self.imitation.expert).is_file(),
                 f"training.imitation.expert: checkpoint not found: {self.imitation.expert!r}")
        _require(self.algorithm in ALGORITHMS,
                 f"training.algorithm must be one of {ALGORITHMS}, got {self.algorithm!r}")
        _require(self.collector_backend in COLLECTOR_BACKENDS,
                 f"training.collector_backend must be one of {COLLECTOR_BACKENDS}, got "
                 f"{self.collector_backend!r}")
        _require(self.value_pass in VALUE_PASSES,
                 f"training.value_pass must be one of {VALUE_PASSES}, got {self.value_pass!r}")
        _require(self.critic_loss in CRITIC_LOSSES,
                 f"training.critic_loss must be one of {CRITIC_LOSSES}, got {self.critic_loss!r}")
        for name in ("n_airspaces", "steps_per_batch", "episodes", "ppo_epochs",
                     "ppo_minibatches", "num_collectors"):
            _require(_positive_int(getattr(self, name)),
                     f"training.{name} must be a positive integer, got {getattr(self, name)!r}")
        _require(self.max_slots is None or _positive_int(self.max_slots),
                 f"training.max_slots must be a positive integer or null, got "
                 f"{self.max_slots!r}")
        # 0 updates: only the imitation phase (or a warm start) makes the policy.
        _require(self.max_updates is None or (isinstance(self.max_updates, int)
                                              and self.max_updates >= 0),
                 f"training.max_updates must be an integer >= 0 or null, got "
                 f"{self.max_updates!r}")
        _require(self.max_wall_time_s is None or self.max_wall_time_s > 0,
                 f"training.max_wall_time_s must be positive or null, got {self.max_wall_time_s!r}")
        for name in ("lr_actor", "lr_critic", "max_grad_norm", "clip_epsilon", "reward_scale"):
            value = getattr(self, name)
            _require(math.isfinite(value) and value > 0,
                     f"training.{name} must be a positive number, got {value!r}")
        for name in ("gamma", "gae_lambda"):
            value = getattr(self, name)
            _require(0.0 <= value <= 1.0, f"training.{name} must be in [0, 1], got {value!r}")
        for name in ("entropy_coef", "critic_coef", "anchor_kl_coef"):
            value = getattr(self, name)
            _require(math.isfinite(value) and value >= 0,
                     f"training.{name} must be a number >= 0, got {value!r}")
        if self.algorithm == "ppo":
            batch = self.n_airspaces * self.steps_per_batch
            _require(self.ppo_minibatches <= batch,
                     f"training.ppo_minibatches={self.ppo_minibatches} exceeds the "
                     f"{batch} airspace-steps of a batch")


@dataclass
class LoggerConfig:
    """Where per-update metrics go: TorchRL's CSV (default), TensorBoard or W&B logger."""

    backend: str = "csv"
    # Experiment name inside the run directory (CSV: <run_dir>/<exp_name>/scalars/*.csv).
    exp_name: str = "train"
    # W&B only.
    project: str = "marl_atc"
    wandb_mode: str = "online"
    # tqdm progress bar over episodes.
    progress_bar: bool = True

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        _require(self.backend in LOGGER_BACKENDS,
                 f"logger.backend must be one of {LOGGER_BACKENDS}, got {self.backend!r}")
        _require(bool(self.exp_name), "logger.exp_name must not be empty")


@dataclass
class TrainConfig:
    """A whole training job: seed, device, output, model, observation, simulator, optimisation,
    logging.

    ``run_dir`` holds ``last.pt`` (every ``checkpoint_every`` updates), ``final.pt`` and the
    logger output; under Hydra it is the job's output directory.  ``resume=True`` continues from
    ``<run_dir>/last.pt`` (a finished run resumes to an immediate stop).
    """

    seed: int = 0
    # "cpu", "cuda[:N]" (must be available) or "auto" (CUDA when available).
    device: str = "cpu"
    num_threads: int = 1
    run_dir: str = "runs/default"
    resume: bool = False
    # Density of the evaluation day this run is meant for (model.md §4); see the module docstring.
    density: float = 1.0
    checkpoint_every: int = 10
    # Name of the experiment variant ("paper" = the paper-faithful setup); stored in the
    # checkpoint, it names the method in evaluation tables (GAT, GAT-<variant>).
    variant: str = "paper"
    model: ModelConfig = field(default_factory=ModelConfig)
    # What the actor and critic observe (validated on construction: ObsSpec is frozen).
    obs: ObsSpec = field(default_factory=ObsSpec)
    # What the aircraft are rewarded (the task's, with ``obs``; Hydra group ``reward=``).
    reward: RewardConfig = field(default_factory=RewardConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    training: TrainingConfig = field(default_factory=TrainingConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)

    @property
    def task(self) -> TaskConfig:
        """The task this job learns: its observation settings and reward."""
        return TaskConfig(reward=self.reward, obs=self.obs)

    def validate(self) -> None:
        """Validate every part; raise ``ValueError`` naming the problem."""
        _require(isinstance(self.seed, int) and self.seed >= 0,
                 f"seed must be an integer >= 0, got {self.seed!r}")
        _require(self.device in ("cpu", "auto") or self.device.startswith("cuda"),
                 f"device must be 'cpu', 'cuda[:N]' or 'auto', got {self.device!r}")
        _require(_positive_int(self.num_threads),
                 f"num_threads must be a positive integer, got {self.num_threads!r}")
        _require(_positive_int(self.checkpoint_every),
                 f"checkpoint_every must be a positive integer, got {self.checkpoint_every!r}")
        _require(math.isfinite(self.density) and self.density >= 0,
                 f"density must be a non-negative number, got {self.density!r}")
        _require(bool(self.run_dir), "run_dir must not be empty")
        _require(bool(self.variant) and self.variant.replace("_", "").isalnum(),
                 f"variant must be a non-empty name of letters, digits and '_', got "
                 f"{self.variant!r}")
        _require(self.sim.traffic.mode in TRAINING_TRAFFIC,
                 f"sim.traffic.mode must be one of {TRAINING_TRAFFIC} for training (the "
                 f"paper's training scenario, or Poisson episodes of sim.traffic.duration_s); "
                 f"got {self.sim.traffic.mode!r}")
        # Potential-based shaping preserves the optimal policy only when the shaping discount
        # (reward.gamma) is the one the learner discounts with (training.gamma).
        _require(math.isclose(self.reward.gamma, self.training.gamma),
                 f"reward.gamma={self.reward.gamma!r} must equal training.gamma="
                 f"{self.training.gamma!r} (the shaping F = γΦ(s') − Φ(s) is policy-invariant "
                 f"only for the learner's own discount); set both")
        self.model.validate()
        self.reward.validate()
        self.sim.validate()
        self.training.validate()
        self.logger.validate()


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """A plain, picklable dict of a (nested) config dataclass, as stored in checkpoints.  An
    ``obs`` field is stored in its own plain-data form (``ObsSpec.to_dict``: opt-in flags only
    when set, so a default observation is stored as before they existed)."""
    if not is_dataclass(cfg):
        raise TypeError(f"expected a config dataclass, got {type(cfg).__name__}")
    out = asdict(cfg)
    obs = getattr(cfg, "obs", None)
    if hasattr(obs, "to_dict"):
        out["obs"] = obs.to_dict()
    return out


def _from_dict(cls: type, data: dict[str, Any], where: str) -> Any:
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(data) - {f.name for f in fields(cls)})
    if unknown:
        raise ValueError(f"unknown config keys at {where or 'top level'}: {unknown}")
    kwargs = {}
    for name, value in data.items():
        hint = hints[name]
        if is_dataclass(hint) and isinstance(value, dict):
            kwargs[name] = _from_dict(hint, value, f"{where}{name}.")
        else:
            kwargs[name] = value
    return cls(**kwargs)


def train_config_from_dict(data: dict[str, Any]) -> TrainConfig:
    """Rebuild a ``TrainConfig`` from :func:`config_to_dict` output (e.g. the ``config`` of a
    checkpoint written since ``obs`` exists; older ones hold the observation settings in
    ``sim``, which ``marl_atc.baselines.checkpoint.obs_spec_from_config`` reads); unknown keys
    raise ``ValueError``."""
    return _from_dict(TrainConfig, data, "")


def train_config_from_hydra(cfg: Any) -> TrainConfig:
    """Convert a composed Hydra ``DictConfig`` into a validated ``TrainConfig``.

    ``OmegaConf.to_object`` would quietly keep keys appended with ``+key=...`` as stray
    attributes; going through :func:`train_config_from_dict` rejects them by name instead.
    """
    from omegaconf import OmegaConf

    config = train_config_from_dict(OmegaConf.to_container(cfg, resolve=True))
    config.validate()
    return config


def register_configs() -> None:
    """Store the schemas in Hydra's ConfigStore (idempotent).

    ``train_schema`` is the top-level schema that ``conf/train.yaml`` lists first in its
    defaults; every group file (``model/gat.yaml`` ...) is merged onto its typed node, so a
    key that the dataclass lacks, or a value of the wrong type, fails at compose time.  The
    nested dataclasses are not stored as options of the ``model``/``training``/``logger``
    groups: ``train_schema`` already types those nodes, and a group entry would be listed by
    ``--help`` as a choice (``model=model_schema``) that is not a configuration.

    ``obs`` is a frozen dataclass (:class:`ObsSpec`), which OmegaConf turns into a read-only
    node; the schema's copy is made writable so that config files and overrides
    (``obs.n_intruders=2``) can set it, while its keys and types stay checked.

    It also defines the resolver ``${marl_atc.experiments_dir:}`` (:data:`EXPERIMENTS_DIR`, an
    absolute path), through which ``conf/train.yaml`` puts the research rounds' configs
    (``experiments/variant/``) on Hydra's search path whatever the working directory.  Hydra
    hands OmegaConf's resolvers to the jobs of a sweep (joblib, submitit and Ray launchers) with
    its singletons, so the jobs find them too.
    """
    from hydra.core.config_store import ConfigStore
    from omegaconf import OmegaConf

    schema = OmegaConf.structured(TrainConfig)
    OmegaConf.set_readonly(schema.obs, False)
    ConfigStore.instance().store(name="train_schema", node=schema)
    OmegaConf.register_new_resolver("marl_atc.experiments_dir", _experiments_dir, replace=True)


#: The research rounds' config tree (``experiments/variant/*.yaml``, the log of docs/variants.md),
#: beside ``conf/`` in the checkout; on the search path of ``conf/train.yaml`` after ``conf/``.
EXPERIMENTS_DIR = Path(__file__).resolve().parents[2] / "experiments"


def _experiments_dir() -> str:
    return str(EXPERIMENTS_DIR)
