"""Helpers shared by the third-party training scripts in ``train/``: env flags and evaluation.

``train/rllib_ppo.py`` (dynamic agents), ``train/torchrl_mappo.py`` and ``train/sb3_ppo.py``
(fixed-agent view) take the same traffic and observation flags; :func:`add_env_arguments` adds
them and :func:`env_kwargs` turns them into the plain-data keyword arguments of
:func:`marl_atc.parallel_env` (plain data so RLlib's ``env_config`` can carry them too).
:func:`greedy_return` scores a policy on one seeded episode of the fixed-agent view, the same
traffic every call, so the scripts can print a before/after return that the traffic draw
does not blur.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["REWARD_PRESETS", "ROOT_CONF_REWARD", "add_env_arguments", "add_run_arguments",
           "env_kwargs", "existing_file",
           "fill_run_defaults", "format_iteration", "greedy_return", "positive_int",
           "reward_preset"]


#: ``--reward`` choices: the paper's reward, or a preset file of ``conf/reward/``.
REWARD_PRESETS = ("paper", "safety")
ROOT_CONF_REWARD = Path(__file__).resolve().parents[2] / "conf" / "reward"


def reward_preset(name: str) -> dict[str, float]:
    """The ``RewardConfig`` fields of ``conf/reward/<name>.yaml`` as a plain dict (``paper``:
    none, the defaults).  Read here, at the scripts' edge, so the third-party scripts fly the
    same reward as ``train/train.py reward=<name>``."""
    if name not in REWARD_PRESETS:
        raise ValueError(f"reward must be one of {REWARD_PRESETS}, got {name!r}")
    if name == "paper":
        return {}
    import yaml

    with open(ROOT_CONF_REWARD / f"{name}.yaml") as f:
        fields = yaml.safe_load(f) or {}
    # interpolations (gamma: ${training.gamma}) belong to Hydra's composition: keep the default
    return {k: v for k, v in fields.items() if not (isinstance(v, str) and "${" in v)}


def positive_int(text: str) -> int:
    """``argparse`` type: an integer >= 1 (a clear error instead of a late crash on 0)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def existing_file(text: str) -> str:
    """``argparse`` type: the path of an existing file."""
    if not Path(text).is_file():
        raise argparse.ArgumentTypeError(f"no such file: {text!r}")
    return text


def add_env_arguments(p: argparse.ArgumentParser, fixed_agents: bool = False,
                      step_limit: int | None = None) -> None:
    """Add ``--traffic --scenario --density --duration-s --step-limit --n-intruders`` (and
    ``--n-slots`` for the fixed-agent view) to ``p``; ``step_limit`` is ``--step-limit``'s
    default."""
    p.add_argument("--traffic", choices=["training", "poisson"], default="training",
                   help="the paper's training scenario, or Poisson traffic (--density)")
    p.add_argument("--scenario", type=existing_file, default=None,
                   help="fly this YAML/CSV list of aircraft every episode instead of --traffic")
    p.add_argument("--density", type=float, default=1.0,
                   help="Poisson traffic density (1.0 = 1300 flights/day)")
    p.add_argument("--duration-s", type=float, default=3600.0,
                   help="Poisson episode length in seconds")
    p.add_argument("--step-limit", type=positive_int, default=step_limit,
                   help="training/scenario traffic: truncate episodes after this many steps"
                        + ("" if step_limit is None else f" (default {step_limit})"))
    p.add_argument("--n-intruders", type=int, default=4,
                   help="nearest intruders in each observation")
    p.add_argument("--reward", choices=REWARD_PRESETS, default="paper",
                   help="the reward: the paper's, or conf/reward/safety.yaml's conflict-averse "
                        "one (its LoS, intrusion and predicted-intrusion costs)")
    if fixed_agents:
        p.add_argument("--n-slots", type=int, default=None,
                       help="slots of the fixed-agent view (default: the traffic's capacity, "
                            "20 in training traffic)")


def add_run_arguments(p: argparse.ArgumentParser, seed_help: str) -> None:
    """Add ``--seed`` (help ``seed_help``), ``--eval-seed`` and ``--num-threads`` to ``p``;
    :func:`fill_run_defaults` resolves ``--eval-seed`` after parsing."""
    p.add_argument("--seed", type=int, default=0, help=seed_help)
    p.add_argument("--eval-seed", type=int, default=None,
                   help="seed of the one evaluation episode (default: 1000 + --seed)")
    p.add_argument("--num-threads", type=positive_int, default=1, help="torch CPU threads")


def fill_run_defaults(args: argparse.Namespace) -> argparse.Namespace:
    """Give ``args.eval_seed`` its default, ``1000 + args.seed``: traffic the training seed's
    episodes do not start from."""
    if args.eval_seed is None:
        args.eval_seed = 1000 + args.seed
    return args


def format_iteration(it: int, row: dict[str, float]) -> str:
    """The one line the training scripts print per iteration: ``iteration N: k=v ...``."""
    return f"iteration {it}: " + " ".join(f"{k}={v:.4g}" for k, v in row.items())


def env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments of ``marl_atc.parallel_env`` from :func:`add_env_arguments`' flags."""
    # ObsSpec.to_dict() form: the kwargs stay plain data (parallel_env accepts either).
    cfg: dict[str, Any] = {"traffic": args.traffic, "obs": {"n_intruders": args.n_intruders}}
    if getattr(args, "scenario", None) is not None:
        cfg = {"scenario": args.scenario, "obs": cfg["obs"]}
    if args.traffic == "poisson" and "scenario" not in cfg:
        cfg.update(density=args.density, duration_s=args.duration_s)
    elif args.step_limit is not None:
        cfg["step_limit"] = args.step_limit
    if getattr(args, "reward", "paper") != "paper":
        cfg.update(reward_preset(args.reward))     # bare RewardConfig field names
    if getattr(args, "n_slots", None) is not None:
        cfg.update(fixed_agents=True, n_slots=args.n_slots)
    elif hasattr(args, "n_slots"):
        cfg["fixed_agents"] = True
    return cfg


def greedy_return(env, act: Callable[[np.ndarray, np.ndarray], np.ndarray], seed: int) -> float:
    """Return of one episode of the fixed-agent view ``env`` from ``reset(seed=seed)``, summed
    over slots and steps.

    ``act(obs, mask)`` gets the stacked ``[N, obs_dim]`` observations and ``[N, 7]`` action masks
    of all slots and returns ``N`` actions (a deterministic policy makes the return a function of
    the policy alone).
    """
    obs, infos = env.reset(seed=seed)
    slots = env.possible_agents
    total = 0.0
    while env.agents:
        actions = act(np.stack([obs[s] for s in slots]),
                      np.stack([infos[s]["action_mask"] for s in slots]).astype(bool))
        obs, rewards, _, _, infos = env.step(dict(zip(slots, np.asarray(actions).tolist(),
                                                      strict=True)))
        total += float(sum(rewards.values()))
    return total
