"""Multi-agent PPO from RLlib on the PettingZoo airspace env: one policy shared by all aircraft.

A third-party library training on ``marl_atc.parallel_env`` as its users would run it, with
aircraft entering and leaving mid-episode (needs ``pip install -e .[rllib]``; ``ray[rllib]``
2.61.0 pins gymnasium 1.2.2, so a virtual environment of its own keeps the project's other
pins)::

    python train/rllib_ppo.py --iterations 20                       # training traffic
    python train/rllib_ppo.py --traffic poisson --density 1.5 --duration-s 3600 --iterations 5
    python train/rllib_ppo.py --iterations 3 --traffic poisson --density 2 --duration-s 600 \
        --train-batch-size 256 --minibatch-size 64 --num-epochs 2      # the test: seconds

The env reaches RLlib through ``marl_atc.env.rllib.RLlibAirspaceEnv`` (RLlib's
``ParallelPettingZooEnv`` with spaces for every possible aircraft), on RLlib's new API stack
(``RLModule``, ``Learner``, ``EnvRunner``).  RLlib's default MLP (``--hidden`` wide, two layers,
separate actor and critic) sees each aircraft's own observation, with ``--n-intruders`` nearest
neighbours in it; this is not the paper's graph network (``train/train.py`` trains that).

What the script adapts, each the RLlib way:

* action masks (``--action-mask``, on by default): the adapter puts ``infos[aircraft]
  ["action_mask"]`` into RLlib's action-masking observation dict and the policy is RLlib's
  ``ActionMaskingTorchRLModule`` (``ray.rllib.examples.rl_modules.classes.action_masking_rlm``),
  so an uncontrollable aircraft samples no-op with probability 1 and gives no policy gradient
  (``--no-action-mask``: RLlib's default ``PPOTorchRLModule``, sampling all 7 actions; the env
  ignores what it must);
* reward scale (``--reward-scale``): RLlib clips each squared value error at
  ``--vf-clip-param`` (10 by default, in reward units: no gradient beyond it), and the safety
  reward's returns run to hundreds, so the adapter scales the rewards the learner sees (the
  printed returns and the held-out evaluation stay in the env's units);
* PPO's other knobs are flags: ``--lmbda`` (GAE lambda), ``--gamma``, ``--clip-epsilon``,
  ``--entropy-coef``, ``--kl-coeff`` (RLlib's adaptive KL term; 0 turns it off),
  ``--vf-loss-coeff``, ``--grad-clip``; RLlib standardises the advantages per batch itself.
  The defaults are RLlib's (lambda 1, clip 0.3, KL 0.2, 256-wide layers).

Each aircraft is an agent of its own, so RLlib's GAE stops at its exit or crash (the
per-aircraft objective) without the fixed-agent view's bookkeeping.  On Poisson 1x days with
``--reward safety`` it learns with (results/third-party/README.md has the run: about 15 min on
2 loaded cores)::

    python train/rllib_ppo.py --traffic poisson --density 1 --duration-s 3600 --reward safety \
        --train-batch-size 512 --minibatch-size 128 --num-epochs 10 --lr 5e-4 --lmbda 0.5 \
        --entropy-coef 0 --kl-coeff 0 --reward-scale 0.01 --hidden 64 \
        --iterations 150 --eval-every 10 --seed 0 --num-env-runners 0 --out runs/rllib_ref

Each iteration prints one line: PPO's losses, the mean return per episode (summed over the
aircraft of an episode, in the env's units; nan until an episode ended), episodes and
aircraft-steps so far, how many distinct aircraft names were sampled, the greedy policy's
return on one fixed evaluation episode (``--eval-seed``, the fixed-agent view's episode as in
``train/torchrl_mappo.py``; line 0: before training; only every ``--eval-every`` iterations and
after the last one, nan between) and the iteration's seconds.  With ``--eval-days`` (default
5) the greedy policy (the RLModule's ``forward_inference``, masked argmax) flies the held-out
days before training, at those iterations and at the end, beside the no-action, random,
nominal and MVP baselines on the same days (``marl_atc.env.train_scripts.HeldOut``, shared with
the other third-party scripts); ``--out DIR`` writes ``DIR/metrics.json`` (the arguments, the
printed rows and that evaluation, which ``train/plot_third_party.py`` plots).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from marl_atc.env.train_scripts import (
    HeldOut,
    SlotPolicy,
    add_env_arguments,
    add_eval_arguments,
    add_run_arguments,
    check_eval_arguments,
    env_kwargs,
    eval_due,
    eval_seeds,
    evaluation_config,
    fill_run_defaults,
    finish_run,
    greedy_return,
    log_iteration,
    positive_int,
    score_policy,
)

ENV_NAME = "marl_atc_airspace"
POLICY = "aircraft"
#: The learner's name in the held-out table.
NAME = "rllib_ppo_mlp"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--iterations", type=positive_int, default=10, help="RLlib train() calls")
    add_env_arguments(p)
    p.add_argument("--train-batch-size", type=positive_int, default=2000,
                   help="env steps per iteration")
    p.add_argument("--minibatch-size", type=positive_int, default=500,
                   help="aircraft-steps per SGD minibatch")
    p.add_argument("--num-epochs", type=positive_int, default=4, help="passes over a batch")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--lmbda", type=float, default=1.0, help="GAE lambda (RLlib's lambda_)")
    p.add_argument("--clip-epsilon", type=float, default=0.3, help="PPO's clip_param")
    p.add_argument("--entropy-coef", type=float, default=0.0)
    p.add_argument("--kl-coeff", type=float, default=0.2,
                   help="initial coefficient of RLlib's adaptive KL loss; 0: no KL loss")
    p.add_argument("--vf-loss-coeff", type=float, default=1.0)
    p.add_argument("--vf-clip-param", type=float, default=10.0,
                   help="clip of each squared value error (in scaled reward units)")
    p.add_argument("--grad-clip", type=float, default=None,
                   help="clip the gradients' global norm (RLlib's grad_clip; default: none)")
    p.add_argument("--hidden", type=positive_int, default=256,
                   help="width of the two tanh layers of the actor and of the critic")
    p.add_argument("--action-mask", action=argparse.BooleanOptionalAction, default=True,
                   help="RLlib's action-masking module over the env's action masks")
    p.add_argument("--reward-scale", type=float, default=1.0,
                   help="multiply the rewards the learner sees by this")
    p.add_argument("--num-env-runners", type=int, default=0,
                   help="0: sample in this process; N: N Ray actors")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance")
    p.add_argument("--address", default=None,
                   help="join a running Ray cluster (e.g. auto) instead of a new local instance")
    add_eval_arguments(p)
    p.add_argument("--out", type=Path, default=None, help="write metrics.json here")
    add_run_arguments(p, seed_help="RLlib's seed (env and torch)")
    args = fill_run_defaults(p.parse_args(argv))
    check_eval_arguments(p, args)
    if args.reward_scale <= 0:
        p.error(f"--reward-scale must be positive, got {args.reward_scale}")
    return args


def env_config(args: argparse.Namespace) -> dict:
    """RLlib's ``env_config``: the keyword arguments of ``marl_atc.parallel_env`` (plain data)
    and the adapter's ``action_mask`` and ``reward_scale``."""
    return {**env_kwargs(args), "action_mask": args.action_mask,
            "reward_scale": args.reward_scale}


def module_spec(args: argparse.Namespace):
    """The shared policy's ``RLModuleSpec``: RLlib's default PPO module, or its action-masking
    one, with ``--hidden``-wide layers."""
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    model_config = {"fcnet_hiddens": [args.hidden, args.hidden], "fcnet_activation": "tanh"}
    if not args.action_mask:
        return RLModuleSpec(model_config=model_config)
    from ray.rllib.examples.rl_modules.classes.action_masking_rlm import (
        ActionMaskingTorchRLModule,
    )

    return RLModuleSpec(module_class=ActionMaskingTorchRLModule, model_config=model_config)


def build_config(args: argparse.Namespace):
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec

    return (
        PPOConfig()
        .environment(ENV_NAME, env_config=env_config(args))
        .multi_agent(policies={POLICY}, policy_mapping_fn=lambda agent_id, *a, **k: POLICY)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={POLICY: module_spec(args)}))
        .env_runners(num_env_runners=args.num_env_runners)
        .training(train_batch_size_per_learner=args.train_batch_size,
                  minibatch_size=args.minibatch_size, num_epochs=args.num_epochs, lr=args.lr,
                  gamma=args.gamma, lambda_=args.lmbda, clip_param=args.clip_epsilon,
                  entropy_coeff=args.entropy_coef, use_kl_loss=args.kl_coeff > 0,
                  kl_coeff=args.kl_coeff, vf_loss_coeff=args.vf_loss_coeff,
                  vf_clip_param=args.vf_clip_param, grad_clip=args.grad_clip)
        .debugging(seed=args.seed)
    )


def summarize(result: dict, reward_scale: float = 1.0) -> dict[str, float]:
    """The numbers printed per iteration (NaN where RLlib reported none yet); the episode
    return is divided by ``reward_scale`` (the env's units)."""
    learner = result.get("learners", {}).get(POLICY, {})
    runners = result.get("env_runners", {})
    out = {k: float(learner.get(k, math.nan))
           for k in ("total_loss", "policy_loss", "vf_loss", "entropy")}
    out["episode_return_mean"] = float(runners.get("episode_return_mean", math.nan)) \
        / reward_scale
    out["episode_len_mean"] = float(runners.get("episode_len_mean", math.nan))
    out["episodes"] = float(runners.get("num_episodes_lifetime", math.nan))
    out["aircraft_steps"] = float(
        runners.get("num_module_steps_sampled_lifetime", {}).get(POLICY, math.nan))
    # Distinct agent names sampled so far: more than were present at reset means aircraft that
    # entered mid-episode were trained on too.
    out["aircraft_names"] = float(len(runners.get("num_agent_steps_sampled_lifetime", {})))
    return out


def greedy_act(module, masked: bool):
    """``act(obs, mask)`` for :func:`greedy_return` and :class:`SlotPolicy`: the RLModule's
    ``forward_inference`` on the fixed-agent view's slots (the aircraft's observation without
    the view's ``active`` flag; the masking module gets the mask in RLlib's observation dict),
    then the most likely allowed action."""
    import torch
    from ray.rllib.core.columns import Columns

    from marl_atc.env.fixed_agents import ACTIVE_INDEX
    from marl_atc.env.rllib import MASK_KEY, OBS_KEY

    def act(obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        shape = mask.shape[:-1]
        own = torch.as_tensor(np.delete(obs, ACTIVE_INDEX % obs.shape[-1], axis=-1)
                              ).reshape(-1, obs.shape[-1] - 1)
        allowed = torch.as_tensor(mask).reshape(-1, mask.shape[-1])
        inputs = {OBS_KEY: own, MASK_KEY: allowed.float()} if masked else own
        with torch.no_grad():
            logits = module.forward_inference({Columns.OBS: inputs})[Columns.ACTION_DIST_INPUTS]
        return logits.masked_fill(~allowed, -torch.inf).argmax(-1).reshape(shape).numpy()

    return act


def evaluate_module(module, masked: bool, pz_env, seeds) -> dict[str, float]:
    """The greedy ``module`` on the held-out days ``seeds`` of the fixed-agent view
    ``pz_env``'s settings."""
    task_config = pz_env.env.task.config
    return score_policy(SlotPolicy(greedy_act(module, masked), task_config, NAME),
                        evaluation_config(pz_env), task_config, seeds)


def train(args: argparse.Namespace, algo) -> list[dict[str, float]]:
    """Run ``args.iterations`` ``algo.train()`` calls with the evaluation around them; returns
    the printed row of each."""
    import marl_atc

    started = time.perf_counter()
    # The evaluation flies the fixed-agent view of the same settings: the protocol's days for
    # the held-out table, and the fixed episode of ``eval_return`` as the other scripts do.
    eval_env = marl_atc.parallel_env(**env_kwargs(args), fixed_agents=True)

    def act():
        # the local EnvRunner's copy (or a remote one's), updated after each train()
        return greedy_act(algo.get_module(POLICY), args.action_mask)

    held_out = HeldOut(eval_env, eval_seeds(args), NAME,
                       lambda: evaluate_module(algo.get_module(POLICY), args.action_mask,
                                               eval_env, held_out.seeds))
    held_out.start()
    before = greedy_return(eval_env, act(), args.eval_seed)
    print(f"iteration 0: eval_return={before:.4g}", flush=True)
    rows = []
    for it in range(1, args.iterations + 1):
        t0 = time.perf_counter()
        row = summarize(algo.train(), args.reward_scale)
        due = eval_due(it, args)
        row.update(eval_return=greedy_return(eval_env, act(), args.eval_seed) if due
                   else math.nan, iteration_s=time.perf_counter() - t0)
        log_iteration(it, row, rows, held_out, due)
    finish_run(args, held_out, before, rows, time.perf_counter() - started, NAME)
    return rows


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    args = parse_args(argv)     # first: --help and bad flags need no Ray
    try:
        import ray
    except ImportError as err:
        raise SystemExit(f"needs the [rllib] extra: pip install -e .[rllib]  ({err})") from err
    import torch
    from ray.tune.registry import register_env

    from marl_atc.env.rllib import make_rllib_env

    torch.set_num_threads(args.num_threads)
    register_env(ENV_NAME, make_rllib_env)
    if args.address:
        ray.init(address=args.address)
    else:
        ray.init(address="local", num_cpus=args.num_cpus, include_dashboard=False)
    try:
        algo = build_config(args).build_algo()
        rows = train(args, algo)
        algo.stop()
    finally:
        ray.shutdown()
    return rows


if __name__ == "__main__":
    main()
