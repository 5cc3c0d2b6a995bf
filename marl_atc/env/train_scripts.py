"""Helpers shared by the third-party training scripts in ``train/``: env flags and evaluation.

``train/rllib_ppo.py`` (dynamic agents), ``train/torchrl_mappo.py`` and ``train/sb3_ppo.py``
(fixed-agent view) take the same traffic and observation flags; :func:`add_env_arguments` adds
them and :func:`env_kwargs` turns them into the plain-data keyword arguments of
:func:`marl_atc.parallel_env` (plain data so RLlib's ``env_config`` can carry them too).
:func:`greedy_return` scores a policy on one seeded episode of the fixed-agent view, the same
traffic every call, so the scripts can print a before/after return that the traffic draw
does not blur.  The held-out evaluation of the fixed-agent scripts is here too:
:func:`add_eval_arguments` (``--eval-every``, ``--eval-days``), :class:`SlotPolicy` (a
per-slot ``act(obs, mask)`` as a policy of the evaluation protocol), :func:`score_policy`
(the protocol's ``fly`` on the held-out days) and :func:`evaluate_baselines`.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["EVAL_BASELINES", "EVAL_METRICS", "REWARD_PRESETS", "ROOT_CONF_REWARD",
           "HeldOut", "SlotPolicy", "add_env_arguments", "add_eval_arguments", "add_run_arguments",
           "check_eval_arguments", "env_kwargs", "eval_due", "eval_seeds", "evaluate_baselines",
           "evaluation_config", "existing_file", "fill_run_defaults", "format_evaluation",
           "format_iteration", "greedy_return", "positive_int", "reward_preset",
           "evaluation_json", "score_policy", "strict_json"]


#: ``--reward`` choices: the paper's reward, or a preset file of ``conf/reward/``.
REWARD_PRESETS = ("paper", "safety")
ROOT_CONF_REWARD = Path(__file__).resolve().parents[2] / "conf" / "reward"

#: Baselines flown on the held-out days beside the learned policy (``make_policy`` names).
EVAL_BASELINES = ("noop", "random", "nominal", "mvp")

#: The per-method entries of the held-out evaluation, in print order.
EVAL_METRICS = ("solved_pct", "los_per_h", "return")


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


# ------------------------------------------------------------------ held-out evaluation
def add_eval_arguments(p: argparse.ArgumentParser, eval_days: int = 5) -> None:
    """Add ``--eval-every`` and ``--eval-days`` (default ``eval_days``) to ``p``;
    :func:`check_eval_arguments` rejects negative values after parsing."""
    p.add_argument("--eval-every", type=int, default=0,
                   help="also fly the held-out days every this many iterations (the learning "
                        "curve in metrics.json's 'curve'; 0: only before and after training)")
    p.add_argument("--eval-days", type=int, default=eval_days,
                   help="held-out days (seeds --eval-seed onwards) flown before and after "
                        "training beside the baselines; 0: none")


def check_eval_arguments(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``p.error`` (exit 2) on a negative ``--eval-days`` or ``--eval-every``."""
    if args.eval_days < 0:
        p.error(f"--eval-days must be 0 or more, got {args.eval_days}")
    if args.eval_every < 0:
        p.error(f"--eval-every must be 0 or more, got {args.eval_every}")


def eval_due(it: int, args: argparse.Namespace) -> bool:
    """Whether iteration ``it`` (from 1) is an evaluation point: every ``--eval-every``
    iterations and the last one."""
    return it == args.iterations or bool(args.eval_every and it % args.eval_every == 0)


def eval_seeds(args: argparse.Namespace) -> list[int]:
    """The held-out days: ``--eval-days`` seeds from ``--eval-seed`` on."""
    return [args.eval_seed + k for k in range(args.eval_days)]


class SlotPolicy:
    """A per-slot policy ``act(obs [B, M, F + 1], mask [B, M, 7]) -> [B, M]`` as a policy of the
    evaluation protocol (``marl_atc.baselines``' interface: ``reset(sim, seeds)``,
    ``act(sim)``), shown what the fixed-agent view shows it: each live aircraft's observation
    (the task's, with its observation noise seeded per day as the env seeds it) followed by
    ``active`` = 1, zeros for an empty slot, and the view's mask (every action for a
    controllable aircraft, only no-op otherwise).  ``act`` sees all ``M`` slots of each of the
    ``B`` days at once, so a graph policy sees each day's aircraft together."""

    def __init__(self, act: Callable[[np.ndarray, np.ndarray], np.ndarray], task_config,
                 name: str):
        from marl_atc.task import Task

        self.slot_act, self.name = act, name
        self.task = Task(copy.deepcopy(task_config))

    def reset(self, sim, seeds: Sequence[int]) -> None:
        """Seed the observation noise of each day from its seed (as ``env.reset(seed=)``)."""
        self.task.seed(sim.n_airspaces, seeds=[int(s) for s in seeds])

    def act(self, sim, rng=None) -> np.ndarray:
        """Greedy actions ``[B, M]`` (0 in empty slots)."""
        from marl_atc.sim.dynamics import N_ACTIONS

        live = sim.present & ~sim.done[:, None]
        feats = self.task.observe(sim)
        obs = np.concatenate([feats, np.ones(live.shape + (1,), np.float32)], axis=-1)
        obs[~live] = 0.0
        mask = np.zeros(live.shape + (N_ACTIONS,), bool)
        mask[..., 0] = True
        mask[..., 1:] = (live & sim.controllable)[..., None]
        actions = np.asarray(self.slot_act(obs, mask)).reshape(live.shape)
        return np.where(live, actions, 0).astype(np.int64)


def evaluation_config(env):
    """The held-out days' ``SimConfig`` for the fixed-agent view ``env``: for Poisson traffic
    the protocol's day (``day_config``) at the run's density and duration, otherwise the run's
    own config."""
    from marl_atc.evaluation import day_config

    cfg = env.config
    if cfg.traffic.mode == "poisson":
        return day_config(cfg.traffic.density, cfg.traffic.duration_s, base=cfg)
    return copy.deepcopy(cfg)


def score_policy(policy, config, task_config, seeds: Sequence[int]) -> dict[str, float]:
    """Fly ``policy`` on the days ``seeds`` of ``config`` (the protocol's ``fly``); the means
    over days of the % of potential conflicts solved, the LoS events per hour and the return
    (the task's reward summed over the aircraft present at each step's start and over steps,
    as :func:`greedy_return` sums it)."""
    from marl_atc.evaluation import fly
    from marl_atc.evaluation.metrics import conflicts_solved_pct, los_per_hour
    from marl_atc.task import Task

    total = np.zeros(len(seeds))

    def add(sim, res, reward) -> None:
        total[:] += np.sum(reward, axis=1, where=res.was_present)

    runs = fly(policy, config, seeds, compute_nominal=False, on_step=add,
               task=Task(copy.deepcopy(task_config)))
    with warnings.catch_warnings():
        # nan when no day had a pair (nanmean warns about the empty mean)
        warnings.simplefilter("ignore", RuntimeWarning)
        solved = float(np.nanmean([conflicts_solved_pct(r) for r in runs]))
    return {"solved_pct": solved, "los_per_h": float(np.mean([los_per_hour(r) for r in runs])),
            "return": float(total.mean())}


def evaluate_baselines(env, seeds: Sequence[int]) -> dict[str, dict[str, float]]:
    """:data:`EVAL_BASELINES` on the held-out days of the fixed-agent view ``env``'s settings."""
    from marl_atc.baselines.registry import make_policy

    config, task_config = evaluation_config(env), env.env.task.config
    return {name: score_policy(make_policy(name), config, task_config, seeds)
            for name in EVAL_BASELINES}


def format_evaluation(table: dict[str, dict[str, float]], seeds: Sequence[int]) -> str:
    """The held-out evaluation as aligned text lines, one per method."""
    width = max([26, *(len(name) + 1 for name in table)])
    lines = [f"held-out evaluation, {len(seeds)} days (seeds {seeds[0]}-{seeds[-1]}):",
             f"  {'method':<{width}}" + "".join(f"{k:>12}" for k in EVAL_METRICS)]
    for name, row in table.items():
        lines.append(f"  {name:<{width}}" + "".join(f"{row[k]:>12.4g}" for k in EVAL_METRICS))
    return "\n".join(lines)


class HeldOut:
    """The held-out evaluation of one training run: the baselines' rows, the learner's curve
    (its points at iteration 0 and at every :func:`eval_due` iteration) and its final row.

    ``score(): dict`` flies the learner on the held-out ``seeds`` (nothing is flown without
    seeds).  Call :meth:`start` before training, :meth:`point` at each evaluation iteration and
    :meth:`finish` after training; :meth:`json` is the metrics file's ``evaluation`` block."""

    def __init__(self, env, seeds: Sequence[int], name: str,
                 score: Callable[[], dict[str, float]]):
        self.seeds, self.name, self.score = list(seeds), name, score
        self.table = evaluate_baselines(env, self.seeds) if self.seeds else {}
        self.curve: list[dict[str, float]] = []

    def start(self) -> None:
        """The untrained learner's row, the curve's first point."""
        if self.seeds:
            self.table[f"{self.name} (untrained)"] = self.score()
            self.curve.append({"iteration": 0, **self.table[f"{self.name} (untrained)"]})

    def point(self, it: int) -> None:
        """The learner on the held-out days after iteration ``it``, printed on one line."""
        if self.seeds:
            point = self.score()
            self.curve.append({"iteration": it, **point})
            # not "iteration N:": that prefix is the one-line-per-iteration log's
            print(f"held-out at iteration {it}: " + ", ".join(
                f"{k}={v:.4g}" for k, v in point.items()), flush=True)

    def finish(self) -> None:
        """The learner's final row (the curve's last point) and the printed table."""
        if self.seeds:
            self.table[self.name] = {k: v for k, v in self.curve[-1].items() if k != "iteration"}
            print(format_evaluation(self.table, self.seeds), flush=True)

    def json(self) -> dict[str, Any]:
        """:func:`evaluation_json` of the run."""
        return evaluation_json(self.table, self.seeds, self.curve)


def log_iteration(it: int, row: dict[str, float], rows: list[dict[str, float]],
                  held_out: HeldOut, due: bool) -> None:
    """Append iteration ``it``'s ``row`` to ``rows``, print it on one line and, when ``due``
    (:func:`eval_due`), add the held-out evaluation's point."""
    rows.append(row)
    print(format_iteration(it, row), flush=True)
    if due:
        held_out.point(it)


def finish_run(args: argparse.Namespace, held_out: HeldOut, before: float,
               rows: Sequence[dict[str, float]], wall_time_s: float, learner: str) -> None:
    """After the last iteration: the held-out table, then (with ``--out``) the metrics.json
    whose first row is the untrained policy's greedy return ``before``."""
    held_out.finish()
    if args.out is not None:
        write_metrics(args.out, args_json(args), [{"eval_return": before}, *rows], wall_time_s,
                      learner, held_out.json())


def strict_json(value: float) -> float | None:
    """``value``, or ``None`` for nan/inf (no aircraft in a batch, no pair on a day): the
    metrics files stay strict JSON."""
    return value if math.isfinite(value) else None


def args_json(args: argparse.Namespace) -> dict[str, Any]:
    """The command line of a run as plain JSON data (paths as strings)."""
    return {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}


def write_metrics(out: str | Path, args_data: dict[str, Any], rows: Sequence[dict[str, float]],
                  wall_time_s: float, learner: str | None = None,
                  evaluation: dict[str, Any] | None = None) -> Path:
    """Write ``out/metrics.json`` atomically (creating ``out``): the run's arguments
    (:func:`args_json`), the ``learner`` name, the wall time, the printed ``rows`` (strict
    JSON) and the held-out ``evaluation`` block (:func:`evaluation_json`), each key only when
    given; ``train/plot_third_party.py`` reads it.  Returns the file's path."""
    from marl_atc.atomic_io import atomic_write_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    metrics: dict[str, Any] = {"args": args_data}
    if learner is not None:
        metrics["learner"] = learner
    metrics["wall_time_s"] = wall_time_s
    metrics["rows"] = [{k: strict_json(v) for k, v in row.items()} for row in rows]
    if evaluation is not None:
        metrics["evaluation"] = evaluation
    return atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=1) + "\n")


def evaluation_json(table: dict[str, dict[str, float]], seeds: Sequence[int],
                    curve: Sequence[dict[str, float]]) -> dict[str, Any]:
    """The ``evaluation`` block of a metrics.json (``train/plot_third_party.py`` reads it): the
    held-out ``seeds``, each method's row of ``table`` and the learner's ``curve``, strict
    JSON."""
    return {"seeds": list(seeds),
            "methods": {name: {k: strict_json(v) for k, v in row.items()}
                        for name, row in table.items()},
            "curve": [{k: strict_json(v) for k, v in point.items()} for point in curve]}
