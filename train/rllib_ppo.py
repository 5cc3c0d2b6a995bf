"""Multi-agent PPO from RLlib on the PettingZoo airspace env: one policy shared by all aircraft.

A third-party library training on ``marl_atc.parallel_env`` as its users would run it, with
aircraft entering and leaving mid-episode (needs ``pip install -e .[rllib]``)::

    python train/rllib_ppo.py --iterations 20                       # training traffic
    python train/rllib_ppo.py --traffic poisson --density 1.5 --duration-s 3600 --iterations 5
    python train/rllib_ppo.py --iterations 3 --traffic poisson --density 2 --duration-s 600 \
        --train-batch-size 256 --minibatch-size 64 --num-epochs 2      # the test: seconds

The env reaches RLlib through ``marl_atc.env.rllib.RLlibAirspaceEnv`` (RLlib's
``ParallelPettingZooEnv`` with spaces for every possible aircraft).  RLlib's default MLP sees
each aircraft's own observation, with ``--n-intruders`` nearest neighbours in it; this is not the
paper's graph network (``train/train.py`` trains that).  Each iteration prints one line:
PPO's losses, the mean return per episode (summed over the aircraft of an episode), episodes
and aircraft-steps so far, and how many distinct aircraft names were sampled.
"""

from __future__ import annotations

import argparse
import math

from marl_atc.env.train_scripts import add_env_arguments, env_kwargs, format_iteration

ENV_NAME = "marl_atc_airspace"
POLICY = "aircraft"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--iterations", type=int, default=10, help="RLlib train() calls")
    add_env_arguments(p)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--train-batch-size", type=int, default=2000,
                   help="env steps per iteration")
    p.add_argument("--minibatch-size", type=int, default=500,
                   help="aircraft-steps per SGD minibatch")
    p.add_argument("--num-epochs", type=int, default=4)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--num-env-runners", type=int, default=0,
                   help="0: sample in this process; N: N Ray actors")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance")
    p.add_argument("--address", default=None,
                   help="join a running Ray cluster (e.g. auto) instead of a new local instance")
    return p.parse_args(argv)


def env_config(args: argparse.Namespace) -> dict:
    """Keyword arguments of ``marl_atc.parallel_env`` (plain data, as RLlib's env_config)."""
    return env_kwargs(args)


def build_config(args: argparse.Namespace):
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    return (
        PPOConfig()
        .environment(ENV_NAME, env_config=env_config(args))
        .multi_agent(policies={POLICY}, policy_mapping_fn=lambda agent_id, *a, **k: POLICY)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={POLICY: RLModuleSpec()}))
        .env_runners(num_env_runners=args.num_env_runners)
        .training(train_batch_size_per_learner=args.train_batch_size,
                  minibatch_size=args.minibatch_size, num_epochs=args.num_epochs, lr=args.lr)
        .debugging(seed=args.seed)
    )


def summarize(result: dict) -> dict[str, float]:
    """The numbers printed per iteration (NaN where RLlib reported none yet)."""
    learner = result.get("learners", {}).get(POLICY, {})
    runners = result.get("env_runners", {})
    out = {k: float(learner.get(k, math.nan))
           for k in ("total_loss", "policy_loss", "vf_loss", "entropy")}
    out["episode_return_mean"] = float(runners.get("episode_return_mean", math.nan))
    out["episode_len_mean"] = float(runners.get("episode_len_mean", math.nan))
    out["episodes"] = float(runners.get("num_episodes_lifetime", math.nan))
    out["aircraft_steps"] = float(
        runners.get("num_module_steps_sampled_lifetime", {}).get(POLICY, math.nan))
    # Distinct agent names sampled so far: more than were present at reset means aircraft that
    # entered mid-episode were trained on too.
    out["aircraft_names"] = float(len(runners.get("num_agent_steps_sampled_lifetime", {})))
    return out


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    args = parse_args(argv)     # first: --help and bad flags need no Ray
    import ray
    from ray.tune.registry import register_env

    from marl_atc.env.rllib import make_rllib_env

    register_env(ENV_NAME, make_rllib_env)
    if args.address:
        ray.init(address=args.address)
    else:
        ray.init(address="local", num_cpus=args.num_cpus, include_dashboard=False)
    rows = []
    try:
        algo = build_config(args).build_algo()
        for it in range(1, args.iterations + 1):
            row = summarize(algo.train())
            rows.append(row)
            print(format_iteration(it, row), flush=True)
        algo.stop()
    finally:
        ray.shutdown()
    return rows


if __name__ == "__main__":
    main()
