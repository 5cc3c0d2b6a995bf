"""Reward ranking check: does a reward rank the rule-based baselines the way safety demands?

A learned policy can only be as safe as the reward's optimum.  This check flies each baseline
(``noop``, ``nominal``, ``mvp``, made by :func:`marl_atc.baselines.registry.make_policy`) on
the same evaluation traffic (:func:`.protocol.day_config`: a Poisson day of ``hours`` at
``density``, airspace b seeded with ``seeds[b]``, so every baseline meets the same aircraft;
flown by :func:`.protocol.fly`) and scores each run by the reward the simulator pays:

    per-aircraft return = Σ_steps Σ_{aircraft present at the step's start} r  /  aircraft spawned

(undiscounted; the shaping F as paid; aircraft still flying when the day ends count with their
partial return).  Per baseline it reports the mean over seeds, the seed spread (population
standard deviation over seeds, and min/max), the LoS events (new C2 entries of a pair) and the
crashes, summed over seeds.

**Verdict**: FIT when ``mean(mvp) − mean(nominal) > margin_spreads · max(std(mvp),
std(nominal))`` (``margin_spreads = 2``; with one seed the spreads are 0) and ``mean(nominal) >
mean(noop)``; NOT FIT otherwise.  MVP resolves conflicts and nominal does not, so a reward under
which nominal wins pays a learner for ignoring conflicts; a reward under which noop beats nominal
does not pay for reaching the goal.

Rewards are ``RewardConfig``s: :func:`reward_config` merges a preset of ``conf/reward/`` (or a
YAML path) and ``key=value`` overrides onto the schema, so a misspelt key fails.  CLI:
``eval/reward_ranking.py``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from marl_atc.baselines.registry import make_policy
from marl_atc.sim.config import SimConfig
from marl_atc.task import RewardConfig, Task, TaskConfig

from .protocol import day_config, fly

__all__ = ["BASELINE_ORDER", "REWARD_CONF_DIR", "BaselineScore", "Ranking", "rank_baselines",
           "reward_config", "reward_label", "score_baseline"]

#: The baselines the verdict compares, in table order.
BASELINE_ORDER = ("noop", "nominal", "mvp")
#: ``conf/reward/`` of the repository (the Hydra group ``reward``).
REWARD_CONF_DIR = Path(__file__).resolve().parents[2] / "conf" / "reward"


def reward_config(preset: str | Path | None = None, overrides: Sequence[str] = (),
                  conf_dir: str | Path = REWARD_CONF_DIR) -> RewardConfig:
    """A validated ``RewardConfig``: the defaults (the paper's reward), then the preset
    ``preset`` (a name of ``conf_dir/<name>.yaml`` or a YAML path), then ``key=value``
    overrides (bare field names; a ``reward.`` prefix is accepted).  Unknown keys, wrong
    types and invalid values raise ``ValueError``."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    node = OmegaConf.structured(RewardConfig)
    try:
        if preset is not None:
            path = Path(preset)
            if path.suffix not in (".yaml", ".yml"):
                path = Path(conf_dir) / f"{preset}.yaml"
            if not path.is_file():
                names = sorted(p.stem for p in Path(conf_dir).glob("*.yaml"))
                raise ValueError(f"unknown reward preset {str(preset)!r}: presets are {names}, "
                                 "or give a YAML path")
            node = OmegaConf.merge(node, OmegaConf.load(path))
        dots = []
        for item in overrides:
            if "=" not in item:
                raise ValueError(f"reward override {item!r} is not key=value")
            dots.append(item.removeprefix("reward."))
        if dots:
            node = OmegaConf.merge(node, OmegaConf.from_dotlist(dots))
        cfg = OmegaConf.to_object(node)
    except OmegaConfBaseException as err:
        raise ValueError(f"bad reward setting: {err}") from err
    cfg.validate()
    return cfg


def reward_label(reward: RewardConfig) -> str:
    """The fields that differ from the paper's reward, ``"paper"`` when none does."""
    paper = RewardConfig()
    diff = [f"{f.name}={getattr(reward, f.name)!r}" for f in dataclasses.fields(RewardConfig)
            if getattr(reward, f.name) != getattr(paper, f.name)]
    return ", ".join(diff) if diff else "paper"


@dataclass
class BaselineScore:
    """One baseline flown on every seed: per-seed arrays, in ``seeds`` order."""

    name: str
    seeds: list[int]
    return_sum: np.ndarray      # Σ over steps and present aircraft of the reward
    n_spawned: np.ndarray
    los_events: np.ndarray
    crash_events: np.ndarray

    @property
    def per_aircraft(self) -> np.ndarray:
        """Return per aircraft spawned, per seed."""
        return self.return_sum / np.maximum(self.n_spawned, 1)

    @property
    def mean(self) -> float:
        return float(self.per_aircraft.mean())

    @property
    def std(self) -> float:
        """Population standard deviation over seeds (0 for one seed)."""
        return float(self.per_aircraft.std())


def score_baseline(name: str, config: SimConfig, seeds: Sequence[int], mvp=None,
                   reward: RewardConfig | None = None) -> BaselineScore:
    """Fly baseline ``name`` on ``config`` (one batch of ``len(seeds)`` airspaces) and sum
    ``reward`` (default: the paper's) paid to the aircraft present at each step's start."""
    seeds = [int(s) for s in seeds]
    total = np.zeros(len(seeds))

    def add(sim, res, r) -> None:
        total[:] += np.sum(r, axis=1, where=res.was_present)

    task = Task(TaskConfig(reward=dataclasses.replace(reward) if reward is not None
                           else RewardConfig()))
    runs = fly(make_policy(name, mvp=mvp), config, seeds, compute_nominal=False, on_step=add,
               task=task)
    return BaselineScore(name, seeds, total,
                         np.array([r.n_spawned for r in runs]),
                         np.array([r.los_events for r in runs]),
                         np.array([r.crash_events for r in runs]))


@dataclass
class Ranking:
    """The scores of the baselines under one reward, on one traffic setting, and the verdict."""

    reward: RewardConfig
    hours: float
    density: float
    seeds: list[int]
    scores: dict[str, BaselineScore] = field(default_factory=dict)
    margin_spreads: float = 2.0

    @property
    def mvp_margin(self) -> float:
        return self.scores["mvp"].mean - self.scores["nominal"].mean

    @property
    def spread(self) -> float:
        """The larger seed spread (std) of MVP and nominal."""
        return max(self.scores["mvp"].std, self.scores["nominal"].std)

    @property
    def goal_margin(self) -> float:
        return self.scores["nominal"].mean - self.scores["noop"].mean

    @property
    def fit(self) -> bool:
        return (self.mvp_margin > self.margin_spreads * self.spread and self.mvp_margin > 0
                and self.goal_margin > 0)

    def format(self, name: str | None = None) -> str:
        """The printed table and verdict line."""
        label = reward_label(self.reward)
        label = "the paper's reward" if label == "paper" else f"differs from the paper's: {label}"
        lines = [f"reward: {name + ' ' if name else ''}({label})",
                 f"traffic: {self.hours:g} h at {self.density:g}x, seeds {self.seeds}",
                 f"{'baseline':<9} {'return/aircraft':>15} {'std':>6} {'min':>8} {'max':>8} "
                 f"{'LoS':>5} {'crashes':>7} {'aircraft':>8}"]
        for key, s in self.scores.items():
            pa = s.per_aircraft
            lines.append(f"{key:<9} {s.mean:>15.2f} {s.std:>6.2f} {pa.min():>8.2f} "
                         f"{pa.max():>8.2f} {int(s.los_events.sum()):>5d} "
                         f"{int(s.crash_events.sum()):>7d} {int(s.n_spawned.sum()):>8d}")
        k = self.margin_spreads
        lines.append(f"verdict: {'FIT' if self.fit else 'NOT FIT'} (mvp - nominal = "
                     f"{self.mvp_margin:+.2f} vs {k:g}*spread = {k * self.spread:.2f}; "
                     f"nominal - noop = {self.goal_margin:+.2f})")
        return "\n".join(lines)


def rank_baselines(reward: RewardConfig, hours: float = 6.0, density: float = 1.0,
                   seeds: Sequence[int] = (0, 1, 2), base: SimConfig | None = None,
                   margin_spreads: float = 2.0, mvp=None) -> Ranking:
    """Fly ``BASELINE_ORDER`` on ``hours`` of the evaluation day at ``density`` under
    ``reward`` (the rest of the simulator from ``base``, default the defaults)."""
    if not hours > 0:
        raise ValueError(f"hours must be positive, got {hours!r}")
    if not seeds:
        raise ValueError("seeds must not be empty")
    config = day_config(density, hours * 3600.0,
                        base=base if base is not None else SimConfig())
    ranking = Ranking(reward, float(hours), float(density), [int(s) for s in seeds],
                      margin_spreads=margin_spreads)
    for name in BASELINE_ORDER:
        ranking.scores[name] = score_baseline(name, config, seeds, mvp=mvp, reward=reward)
    return ranking
