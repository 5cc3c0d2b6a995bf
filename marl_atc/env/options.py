"""Flat keyword arguments of :func:`marl_atc.env.parallel_env`, mapped onto :class:`SimConfig`
and the task's :class:`~marl_atc.task.RewardConfig`.

Every field of ``SimConfig``, of its sub-configs (``airspace``, ``traffic``, ``world``) and of
the reward (``reward``: the task's, not the simulator's) may be given by its bare name
(``density=1.5``, ``c2_radius_m=9000``, ``command_delay_steps=2``, ``goal_reward=2``); field
names are unique across them, so the mapping is unambiguous.  A few conveniences sit on top:

* ``traffic="poisson"`` sets ``traffic.mode`` (a ``TrafficConfig`` instance replaces the whole
  sub-config; the same holds for ``airspace=``, ``world=`` and ``reward=``);
* ``scenario=<list | path>`` alone implies ``traffic.mode="scenario"``;
* ``max_cycles`` is an alias of ``step_limit`` (PettingZoo's ``make`` passes that name).

What an aircraft observes is not a ``SimConfig`` field: it is the environment's ``obs`` argument
(:class:`marl_atc.sim.ObsSpec`); ``n_intruders=`` and ``intruder_features=`` here raise a
``TypeError`` that says so.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import numbers
from collections.abc import Mapping
from typing import Any

from ..sim.config import AirspaceConfig, SimConfig, TrafficConfig, WorldConfig
from ..sim.obs_spec import ObsSpec
from ..sim.traffic import ScenarioTraffic, traffic_mode
from ..task.config import RewardConfig, TaskConfig

_SUBCONFIGS: dict[str, type] = {"airspace": AirspaceConfig, "reward": RewardConfig,
                                "traffic": TrafficConfig, "world": WorldConfig}
_ALIASES = {"max_cycles": "step_limit"}


def _field_index() -> dict[str, tuple[str | None, dataclasses.Field]]:
    """Bare field name → (sub-config name or None for top level, field)."""
    index: dict[str, tuple[str | None, dataclasses.Field]] = {}
    for f in dataclasses.fields(SimConfig):
        if f.name not in _SUBCONFIGS:
            index[f.name] = (None, f)
    for sub, cls in _SUBCONFIGS.items():
        for f in dataclasses.fields(cls):
            if f.name in index:  # would make a flat name ambiguous; fail loudly at import
                raise RuntimeError(f"config field name {f.name!r} is not unique")
            index[f.name] = (sub, f)
    return index


_FIELDS = _field_index()

#: Every flat keyword accepted besides ``config`` and ``render_mode``.
FLAT_KWARGS: tuple[str, ...] = tuple(sorted(set(_FIELDS) | set(_SUBCONFIGS) | set(_ALIASES)))


def _coerce(name: str, field: dataclasses.Field, value: Any) -> Any:
    """Check a flat override against its field's default type (the dataclasses carry no runtime
    type checks, and ``validate`` would otherwise fail with an obscure ``TypeError``)."""
    default = field.default
    if default is dataclasses.MISSING or default is None:
        return value
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be True or False, got {value!r}")
        return value
    if isinstance(default, numbers.Integral):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(f"{name} must be an integer, got {value!r}")
        if not (math.isfinite(value) and float(value).is_integer()):
            raise ValueError(f"{name} must be an integer, got {value!r}")
        return int(value)
    if isinstance(default, numbers.Real):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(f"{name} must be a number, got {value!r}")
        return float(value)
    if isinstance(default, str) and not isinstance(value, str):
        raise ValueError(f"{name} must be a string, got {value!r}")
    return value


#: Observation settings: fields of ``ObsSpec`` (``obs=``), not flat keywords.
_OBS_FIELDS = tuple(f.name for f in dataclasses.fields(ObsSpec))


def _unknown(name: str) -> TypeError:
    obs_close = difflib.get_close_matches(name, _OBS_FIELDS, n=1)
    if obs_close and obs_close[0] not in _FIELDS:
        return TypeError(f"parallel_env() got an unknown keyword argument {name!r}: the "
                         f"observation settings go in obs=ObsSpec({obs_close[0]}=...) "
                         f"(marl_atc.sim.ObsSpec)")
    close = difflib.get_close_matches(name, FLAT_KWARGS + ("config", "render_mode", "obs"), n=3)
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    return TypeError(f"parallel_env() got an unknown keyword argument {name!r}{hint} "
                     "(valid: config, render_mode, obs and any SimConfig / sub-config field name)")


def build_config(config: SimConfig | None = None, **overrides: Any
                 ) -> tuple[SimConfig, RewardConfig]:
    """Return validated copies of ``config`` (default ``SimConfig()``) and of the reward
    (``reward=``, default ``RewardConfig()``: the paper's) with flat overrides.

    Raises ``TypeError`` for an unknown keyword (naming it, with close matches) and
    ``ValueError`` for an invalid value.  The caller's configs are never mutated.
    """
    if config is None:
        cfg = SimConfig()
    elif isinstance(config, SimConfig):
        cfg = copy.deepcopy(config)
    else:
        raise TypeError(f"config must be a SimConfig or None, got {type(config).__name__}")
    targets: dict[str | None, Any] = {None: cfg, "airspace": cfg.airspace,
                                      "traffic": cfg.traffic, "world": cfg.world,
                                      "reward": RewardConfig()}

    flat: dict[str, Any] = {}
    for key, value in overrides.items():
        if key in _SUBCONFIGS and isinstance(value, _SUBCONFIGS[key]):
            targets[key] = copy.deepcopy(value)
        elif key == "traffic" and isinstance(value, str):
            flat["mode"] = value
        elif key in _SUBCONFIGS:
            raise ValueError(f"{key} must be a {_SUBCONFIGS[key].__name__}"
                             + (" or a traffic mode string" if key == "traffic" else "")
                             + f", got {value!r}")
        else:
            name = _ALIASES.get(key, key)
            if name not in _FIELDS:
                raise _unknown(key)
            if name in flat:
                raise TypeError(f"parallel_env() got {name!r} twice (also as an alias)")
            flat[name] = value

    # Sub-config instances are applied first, so flat fields win regardless of keyword order.
    for name, value in flat.items():
        sub, field = _FIELDS[name]
        setattr(targets[sub], name, _coerce(name, field, value))
    cfg.airspace, cfg.traffic, cfg.world = (targets["airspace"], targets["traffic"],
                                            targets["world"])

    if "scenario" in flat and flat["scenario"] is not None:
        if "mode" not in flat:
            cfg.traffic.mode = ScenarioTraffic.name
        elif cfg.traffic.mode != ScenarioTraffic.name:
            raise ValueError(f"scenario= only applies to traffic={ScenarioTraffic.name!r}, got "
                             f"traffic={cfg.traffic.mode!r}")
    if "step_limit" in flat:
        mode = traffic_mode(cfg.traffic)
        if mode.step_limit_from != "step_limit":   # the mode derives it from another field
            raise ValueError(f"in traffic={mode.name!r} the step limit is "
                             f"{mode.step_limit_from} / decision_dt_s ({cfg.step_limit} steps); "
                             f"set {mode.step_limit_from} instead of step_limit")
    cfg.validate()
    targets["reward"].validate()
    return cfg, targets["reward"]


def task_config(task: TaskConfig | None, obs: ObsSpec | Mapping[str, Any] | None,
                reward: RewardConfig) -> TaskConfig:
    """The face's task: ``task`` (a copy), or the one of ``obs=`` (``ObsSpec.of``) and the reward
    of the flat keywords; raises ``TypeError`` when ``task`` is given beside either."""
    if task is None:
        return TaskConfig(reward=reward, obs=ObsSpec.of(obs))
    if not isinstance(task, TaskConfig):
        raise TypeError(f"task must be a TaskConfig or None, got {type(task).__name__}")
    if obs is not None or reward != RewardConfig():
        raise TypeError("task= holds the observation settings and the reward: give obs= and "
                        "the reward's fields inside it, not beside it")
    return copy.deepcopy(task)
