"""Typed configuration of an evaluation job (``eval/evaluate.py``, ``conf/evaluate.yaml``).

``EvalConfig`` is a plain dataclass; :func:`register_configs` stores it in Hydra's ConfigStore as
``evaluate_schema`` (``conf/evaluate.yaml`` lists it first in its defaults), so a misspelt key or
a wrong type fails when the config is composed.
"""

# No ``from __future__ import annotations``: OmegaConf reads these annotations at runtime.
import math
from dataclasses import dataclass, field

from marl_atc.baselines.mvp import MVPConfig
from marl_atc.baselines.planner import PlannerConfig
from marl_atc.baselines.registry import BASELINES
from marl_atc.baselines.surveillance import SurveillanceConfig
from marl_atc.sim.config import WorldConfig

__all__ = ["LEARNED_DENSITY_MODES", "TRAFFIC_PRESETS", "EvalConfig", "register_configs"]

#: Named traffic calibrations: pairs per day at 1× (model.md §4: 1300 flights/day, or the rate that
#: reproduces the paper's mean count of ≈ 11 aircraft).
TRAFFIC_PRESETS = {"spec": 650.0, "paper_count": 442.0}
LEARNED_DENSITY_MODES = ("checkpoint", "all")


@dataclass
class EvalConfig:
    """One evaluation job: which methods, which densities, which seeds, where the results go.

    Learned methods come from ``sweep_dir`` (every ``final.pt`` below it) and/or explicit
    ``checkpoints``; they are grouped by method - the graph layer and variant stored in each
    checkpoint ("GAT", "GCN", "GAT-<variant>") - and its stored ``density``.
    ``learned_density="checkpoint"`` evaluates each group at its stored density (if listed in
    ``densities``); ``"all"`` evaluates every method's checkpoints at every density.  Baselines
    fly every density with B = len(seeds).  ``hybrid=True`` also flies every learned cell with
    the MVP resolver as a safety filter (``marl_atc.baselines.hybrid``), as a method of its own
    named ``"<method>+MVP filter (hybrid)"`` (``mvp.*`` configures the filter).  ``world.*``
    (:class:`~marl_atc.sim.config.WorldConfig`: command latency, non-compliance, wind) is the
    world every method's day flies in, the DEP twin's included (default: the ideal one).
    ``surveillance.*`` (:class:`~marl_atc.baselines.surveillance.SurveillanceConfig`: position,
    altitude and velocity noise, dropout) is what every controller sees of the other aircraft,
    learned and rules alike (default: the truth; not defined for the planner).
    """

    sweep_dir: str | None = None
    checkpoints: list[str] = field(default_factory=list)
    baselines: list[str] = field(default_factory=lambda: ["noop", "nominal", "mvp"])
    densities: list[float] = field(default_factory=lambda: [1.0, 1.5])
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2, 3, 4])
    duration_s: float = 86_400.0
    # Sample learned actions from the masked softmax instead of the argmax.
    sample: bool = False
    out_dir: str = "results/eval"
    overwrite: bool = False
    learned_density: str = "checkpoint"
    # Also evaluate every learned method behind the MVP safety filter, labelled as a hybrid.
    hybrid: bool = False
    # "spec" (650 pairs/day at 1x) or "paper_count" (442, the paper's mean aircraft count).
    traffic_preset: str = "spec"
    # The no-resolution twin of DEP: "noop" (model.md) or "nominal" (flight plans, no avoidance).
    dep_twin: str = "noop"
    device: str = "cpu"
    num_threads: int = 1
    progress: bool = True
    plots: bool = True
    # The traffic picture shows [plot_hour, plot_hour + 1) h of the first seed.
    plot_hour: int = 1
    mvp: MVPConfig = field(default_factory=MVPConfig)
    # The look-ahead planner baseline (``baselines=[planner]``, marl_atc/baselines/planner.py).
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    # The world the evaluation day flies in (SimConfig.world; all options off by default).
    world: WorldConfig = field(default_factory=WorldConfig)
    # What every controller sees of the others (baselines/surveillance.py; all 0 = the truth).
    surveillance: SurveillanceConfig = field(default_factory=SurveillanceConfig)

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        unknown = [b for b in self.baselines if b not in BASELINES]
        if unknown:
            raise ValueError(f"unknown baseline(s) {unknown}: valid baselines are "
                             f"{sorted(BASELINES)}")
        if len(set(self.baselines)) != len(self.baselines):
            raise ValueError(f"baselines lists a name twice: {list(self.baselines)}")
        if not self.densities:
            raise ValueError("densities must not be empty")
        for d in self.densities:
            if not (math.isfinite(d) and d > 0):
                raise ValueError(f"densities must be positive numbers, got {d!r}")
        if len(set(self.densities)) != len(self.densities):
            raise ValueError(f"densities lists a value twice: {list(self.densities)}")
        if not self.seeds:
            raise ValueError("seeds must not be empty")
        if len(set(self.seeds)) != len(self.seeds) or any(s < 0 for s in self.seeds):
            raise ValueError(f"seeds must be distinct integers >= 0, got {list(self.seeds)}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration_s must be positive, got {self.duration_s!r}")
        if self.learned_density not in LEARNED_DENSITY_MODES:
            raise ValueError(f"learned_density must be one of {LEARNED_DENSITY_MODES}, got "
                             f"{self.learned_density!r}")
        if self.traffic_preset not in TRAFFIC_PRESETS:
            raise ValueError(f"traffic_preset must be one of {sorted(TRAFFIC_PRESETS)}, got "
                             f"{self.traffic_preset!r}")
        if self.dep_twin not in ("noop", "nominal"):
            raise ValueError(f"dep_twin must be 'noop' or 'nominal', got {self.dep_twin!r}")
        if not self.out_dir:
            raise ValueError("out_dir must not be empty")
        if self.num_threads < 1:
            raise ValueError("num_threads must be >= 1")
        if self.plot_hour < 0:
            raise ValueError("plot_hour must be >= 0")
        if not self.baselines and not self.checkpoints and not self.sweep_dir:
            raise ValueError("nothing to evaluate: give baselines, checkpoints or sweep_dir")
        self.mvp.validate()
        self.planner.validate()
        self.world.validate()
        self.surveillance.validate()
        if not self.surveillance.exact and "planner" in self.baselines:
            raise ValueError("surveillance noise is not defined for the planner (its look-ahead "
                             "flies copies of the true airspace): drop it from baselines or "
                             "leave surveillance.* at 0")


def register_configs() -> None:
    """Store ``EvalConfig`` as ``evaluate_schema`` in Hydra's ConfigStore (idempotent)."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="evaluate_schema", node=EvalConfig)
