"""SB3's PPO or sb3-contrib's MaskablePPO on the fixed-agent view: one policy shared by all slots.

PettingZoo's own route to SB3 (needs ``pip install -e .[sb3]``): SuperSuit's
``pettingzoo_env_to_vec_env_v1`` turns the N slots of
``marl_atc.parallel_env(..., fixed_agents=True)`` into N vector-env entries and
``concat_vec_envs_v1(..., base_class="stable_baselines3")`` into an SB3 ``VecEnv``, so SB3's
single-agent PPO trains one ``MlpPolicy`` on every slot's experience (parameter sharing)::

    python train/sb3_ppo.py --iterations 20                         # training traffic, PPO
    python train/sb3_ppo.py --algo maskable_ppo --traffic poisson --density 1 \
        --duration-s 3600 --out runs/sb3_maskable                   # masked, Poisson 1x
    python train/sb3_ppo.py --iterations 4 --n-steps 100 --step-limit 100 \
        --batch-size 500 --n-epochs 4                               # the test: seconds

``--algo`` picks the learner (docs/third_party_sb3.md has the measured run):

* ``ppo`` (the default): SB3's PPO, as the route gives it: no action masks, so it samples all
  7 actions everywhere (the env ignores a valid action for an empty slot or an uncontrollable
  aircraft) and its rewards are the env's, unscaled;
* ``maskable_ppo``: sb3-contrib's ``MaskablePPO``.  SuperSuit does hand each slot's
  ``infos[slot]["action_mask"]`` through (in the step's infos, and in ``reset_infos`` after a
  reset), SB3 just never reads it; the ``SlotActionMasks`` wrapper keeps the mask of each
  entry's current observation and answers sb3-contrib's ``get_action_masks`` (its
  ``env_method("action_masks")``), so the rollout samples, and the update's log-probabilities
  and entropy are computed, over the allowed actions only: an empty slot or an uncontrollable
  aircraft always takes no-op with probability 1 and gives no policy gradient.  The rewards
  are divided by a running estimate of the discounted return's spread (``VecNormalize`` on the
  reward only, unclipped, so a crash still costs 100 conflicts' worth); the observations,
  already scaled by the env (own features in ±1, intruder terms mostly within ±5), pass
  unchanged.  Its defaults (:data:`ALGO_DEFAULTS`) are sized for Poisson days; the one that
  matters most is GAE's ``lambda = 0.5``: the shaped reward pays each step toward the goal at
  once, and a short advantage horizon keeps that signal above the noise of the other aircraft
  (with SB3's 0.95 it did not learn in 40 iterations).  Every flag overrides them.

What the route leaves out and what this script adds for both (the env card's "Fixed-agent view"):

* aircraft ends: ``AircraftEnds`` marks a slot ``done`` in the step its aircraft exits or
  crashes (``infos[slot]["ended_terminated"]``), so SB3's GAE stops that aircraft's return there
  instead of bootstrapping into the next aircraft of the slot (SB3 never resets a vector entry
  itself, so an early ``done`` changes only the advantage);
* the step limit: SuperSuit folds ``truncated`` into ``done``, so SB3 would not bootstrap a
  flying aircraft at the step limit; ``AircraftEnds`` sets SB3's
  ``info["TimeLimit.truncated"]`` from ``ended_truncated``, and SB3 bootstraps from
  ``terminal_observation``;
* no loss mask: SB3 trains on every slot-step, empty slots included (with masks their policy
  term is zero; their value term remains).

Each iteration is one SB3 rollout (``--n-steps`` env steps, each with N agent-steps) and one
``train()``; it prints SB3's losses, the mean reward per aircraft-step of the rollout it trained
on (collected by the current policy), the deterministic policy's return on one fixed evaluation
episode (``--eval-seed``; line 0: before training), the agent-steps so far and the iteration's
wall time.  Before training and after the last iteration the greedy policy (masked for
``maskable_ppo``) flies ``--eval-days`` held-out days (seeds ``--eval-seed`` onwards; a Poisson
run's days are the evaluation protocol's days at its ``--density`` and ``--duration-s``) with
the protocol's ``fly``, beside the no-action, random and MVP baselines on the same days, and the
script prints each one's % of potential conflicts solved, LoS events per hour and return (summed
over aircraft and steps, per day).  ``--out DIR`` writes ``DIR/metrics.json`` (arguments, rows,
that evaluation), ``DIR/model.zip`` (SB3's ``save``) and, when the reward is normalised,
``DIR/vecnormalize.pkl``.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import random
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

# score_policy is not used here: imported so that the tests (and users) keep reaching the
# held-out evaluation through this module, where it used to live.
from marl_atc.env.train_scripts import (  # noqa: F401
    SlotPolicy,
    add_env_arguments,
    add_eval_arguments,
    add_run_arguments,
    args_json,
    check_eval_arguments,
    env_kwargs,
    eval_seeds,
    evaluate_baselines,
    evaluation_config,
    evaluation_json,
    fill_run_defaults,
    format_evaluation,
    format_iteration,
    greedy_return,
    positive_int,
    score_policy,
    write_metrics,
)

#: SB3 logger entries printed per iteration, under shorter names.
LOSS_TERMS = {"train/loss": "loss", "train/policy_gradient_loss": "policy_loss",
              "train/value_loss": "value_loss", "train/entropy_loss": "entropy_loss",
              "train/approx_kl": "approx_kl"}

#: The learners of ``--algo``.
ALGOS = ("ppo", "maskable_ppo")

#: Hyperparameters per ``--algo`` where the flag is not given.  Plain PPO keeps the values this
#: script always had; MaskablePPO's are sized for Poisson days (docs/third_party_sb3.md).
ALGO_DEFAULTS = {
    "ppo": {"n_steps": 200, "batch_size": 1000, "n_epochs": 4, "lr": 3e-4, "ent_coef": 0.01,
            "gae_lambda": 0.95, "normalize_reward": False},
    "maskable_ppo": {"n_steps": 256, "batch_size": 1024, "n_epochs": 10, "lr": 1e-3,
                     "ent_coef": 0.0, "gae_lambda": 0.5, "normalize_reward": True},
}

class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows defaults, except ``None`` ones: those flags' help says what they default to."""

    def _get_help_string(self, action):
        return action.help if action.default is None else super()._get_help_string(action)


def _per_algo(key: str) -> str:
    """Help suffix listing ``key``'s default for each ``--algo``."""
    return " (default: " + ", ".join(f"{algo} {ALGO_DEFAULTS[algo][key]}"
                                     for algo in ALGOS) + ")"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line; flags left out take ``--algo``'s :data:`ALGO_DEFAULTS`."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=_HelpFormatter)
    p.add_argument("--algo", choices=ALGOS, default="ppo",
                   help="SB3's PPO without masks, or sb3-contrib's MaskablePPO with the env's "
                        "action masks and a normalised reward")
    p.add_argument("--iterations", type=positive_int, default=10,
                   help="SB3 rollout-then-train rounds")
    add_env_arguments(p, fixed_agents=True, step_limit=200)
    p.add_argument("--n-steps", type=positive_int, default=None,
                   help="env steps per rollout (each has n_slots agent-steps)"
                        + _per_algo("n_steps"))
    p.add_argument("--batch-size", type=positive_int, default=None,
                   help="agent-steps per SGD minibatch" + _per_algo("batch_size"))
    p.add_argument("--n-epochs", type=positive_int, default=None,
                   help="passes over a rollout" + _per_algo("n_epochs"))
    p.add_argument("--lr", type=float, default=None, help="Adam step size" + _per_algo("lr"))
    p.add_argument("--ent-coef", type=float, default=None,
                   help="entropy bonus" + _per_algo("ent_coef"))
    p.add_argument("--gamma", type=float, default=0.99, help="discount of PPO's returns")
    p.add_argument("--gae-lambda", type=float, default=None,
                   help="GAE's lambda" + _per_algo("gae_lambda"))
    p.add_argument("--normalize-reward", action=argparse.BooleanOptionalAction, default=None,
                   help="divide rewards by the running spread of the discounted return "
                        "(VecNormalize, reward only)" + _per_algo("normalize_reward"))
    p.add_argument("--num-vec-envs", type=positive_int, default=1,
                   help="airspaces stepped side by side (in this process)")
    add_eval_arguments(p)
    p.add_argument("--out", type=Path, default=None,
                   help="write metrics.json, model.zip (and vecnormalize.pkl) here")
    add_run_arguments(p, seed_help="env and SB3 seed")
    args = fill_run_defaults(p.parse_args(argv))
    check_eval_arguments(p, args)
    for key, value in ALGO_DEFAULTS[args.algo].items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    return args


def algo_class(algo: str):
    """The SB3 class of ``--algo``; a clear error when its package is missing."""
    try:
        if algo == "maskable_ppo":
            from sb3_contrib import MaskablePPO
            return MaskablePPO
        from stable_baselines3 import PPO
        return PPO
    except ImportError as err:
        raise SystemExit(f"--algo {algo} needs the [sb3] extra (stable-baselines3, supersuit, "
                         f"sb3-contrib): pip install -e .[sb3]  ({err})") from err


def make_vec_env(args: argparse.Namespace):
    """The SB3 ``VecEnv`` over ``--num-vec-envs`` fixed-agent airspaces, with ``AircraftEnds``
    on top; for ``maskable_ppo`` also ``SlotActionMasks``, and ``VecNormalize`` (reward only)
    when ``--normalize-reward``."""
    import supersuit as ss

    import marl_atc

    par_env = marl_atc.parallel_env(**env_kwargs(args))
    vec = ss.pettingzoo_env_to_vec_env_v1(par_env)
    # num_cpus=0: all airspaces in this process (SuperSuit's multiprocessing needs picklable
    # env constructors and buys nothing at the test's size).
    vec = ss.concat_vec_envs_v1(vec, args.num_vec_envs, num_cpus=0,
                                base_class="stable_baselines3")
    # Seeded here, not through SB3: PPO(seed=...) calls VecEnv.seed(), which fails on
    # SuperSuit's ConcatVecEnv ("AttributeError: 'ConcatVecEnv' object has no attribute 'seed'",
    # supersuit 3.11 + SB3 2.9).  After the copy, not before: the airspaces are cloudpickled
    # copies of one env, so seeding before it would fly the same traffic in all of them;
    # ConcatVecEnv.reset(seed=s) gives airspace i seed s + i, and later unseeded resets
    # continue each one's own generator.
    vec.venv.reset(seed=args.seed)
    classes = _wrapper_classes()
    vec = classes["AircraftEnds"](vec)
    if args.algo == "maskable_ppo":
        vec = classes["SlotActionMasks"](vec)
    if args.normalize_reward:
        from stable_baselines3.common.vec_env import VecNormalize

        # Reward only: the observations are already O(1), and normalising them would also
        # fold the empty slots' zeros into the statistics.  No clipping: a crash (-100) must
        # stay far worse than a conflict (-1).
        vec = VecNormalize(vec, norm_obs=False, norm_reward=True, clip_reward=math.inf,
                           gamma=args.gamma)
    return vec


def _wrapper_classes() -> dict[str, type]:
    # Built on first use, so that --help and importing this module work without the [sb3] extra.
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class AircraftEnds(VecEnvWrapper):
        """Per-aircraft ``done`` and SB3's truncation flag for the SuperSuit vector env (see the
        module docstring); also tallies the reward per aircraft-step.  Observations and rewards
        pass unchanged."""

        def __init__(self, venv):
            super().__init__(venv)
            self._active = np.zeros(venv.num_envs, bool)
            self._reward_sum, self._aircraft_steps = 0.0, 0

        def reset(self):
            obs = self.venv.reset()
            # SB3's convention: a VecEnv's reset infos sit in reset_infos; passed up for
            # SlotActionMasks.
            self.reset_infos = self.venv.reset_infos
            self._active = obs[:, -1] > 0
            return obs

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            # Tallied here, not from SB3's rollout buffer: SB3 adds the bootstrap value to the
            # stored reward of a truncated step.
            self._reward_sum += float(rewards[self._active].sum())
            self._aircraft_steps += int(self._active.sum())
            self._active = obs[:, -1] > 0      # after an episode end: the reset's observation
            dones = dones.copy()
            for i, info in enumerate(infos):
                if dones[i]:
                    # Episode end: an aircraft still flying was cut by the step limit.
                    info["TimeLimit.truncated"] = bool(info["ended_truncated"])
                elif info["ended_terminated"]:
                    dones[i] = True
            return obs, rewards, dones, infos

        def pop_reward_per_aircraft_step(self) -> float:
            """Mean reward per occupied slot-step since the last call (nan if none)."""
            out = self._reward_sum / self._aircraft_steps if self._aircraft_steps else math.nan
            self._reward_sum, self._aircraft_steps = 0.0, 0
            return out

    class SlotActionMasks(VecEnvWrapper):
        """The action mask of each entry's current observation, for sb3-contrib.

        SuperSuit passes ``infos[slot]["action_mask"]`` in each step's infos (after an episode
        end: the reset's, merged in) and in ``reset_infos``; this keeps the latest and answers
        ``env_method("action_masks")`` (what ``get_action_masks`` calls) and
        ``has_attr("action_masks")`` (``is_masking_supported``) itself, one ``[7]`` bool row
        per entry.  Everything else passes unchanged."""

        METHOD = "action_masks"

        def __init__(self, venv):
            super().__init__(venv)
            self._masks = np.ones((venv.num_envs, venv.action_space.n), bool)

        def reset(self):
            obs = self.venv.reset()
            self.reset_infos = self.venv.reset_infos
            self._masks = self._stack(self.reset_infos)
            return obs

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            self._masks = self._stack(infos)
            return obs, rewards, dones, infos

        @staticmethod
        def _stack(infos: Sequence[dict]) -> np.ndarray:
            return np.stack([np.asarray(info["action_mask"], bool) for info in infos])

        def action_masks(self) -> np.ndarray:
            """``[num_envs, 7]`` bool: the allowed actions of each entry's current
            observation (a copy)."""
            return self._masks.copy()

        def has_attr(self, attr_name: str) -> bool:
            return attr_name == self.METHOD or self.venv.has_attr(attr_name)

        def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
            if method_name != self.METHOD:
                return self.venv.env_method(method_name, *method_args, indices=indices,
                                            **method_kwargs)
            rows = self._masks if indices is None else self._masks[np.atleast_1d(indices)]
            return list(rows.copy())

    return {"AircraftEnds": AircraftEnds, "SlotActionMasks": SlotActionMasks}


def unwrap_aircraft_ends(env):
    """The ``AircraftEnds`` wrapper inside ``env`` (it keeps the reward tally)."""
    while type(env).__name__ != "AircraftEnds":
        env = env.venv
    return env


@contextlib.contextmanager
def seeded_global_rngs(seed: int):
    """Seed the global ``random``, ``numpy`` and ``torch`` generators for the block and restore
    their states afterwards: SB3 draws from all three (weights, action sampling, minibatch
    order) and offers no way to pass generators of its own."""
    import torch

    py_state, np_state = random.getstate(), np.random.get_state()
    with torch.random.fork_rng():
        random.seed(seed)
        np.random.seed(seed)
        torch.manual_seed(seed)
        try:
            yield
        finally:
            random.setstate(py_state)
            np.random.set_state(np_state)


def greedy_actions(model, obs: np.ndarray, mask: np.ndarray, masked: bool) -> np.ndarray:
    """The deterministic policy's actions for stacked slot observations ``[n, obs_dim]``; with
    ``masked`` (MaskablePPO) the argmax runs over the allowed actions ``mask [n, 7]`` only."""
    if masked:
        return model.predict(obs, deterministic=True, action_masks=mask)[0]
    # SB3's PPO has no masks; the env ignores a valid action for an empty slot.
    return model.predict(obs, deterministic=True)[0]


class SB3Policy(SlotPolicy):
    """A trained SB3 model as a policy of the evaluation protocol: :class:`SlotPolicy` with the
    model's greedy actions (masked for ``masked``, i.e. MaskablePPO)."""

    def __init__(self, model, task_config, masked: bool, name: str):
        self.model, self.masked = model, masked

        def act(obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
            # SB3 takes a flat batch of slot observations: [B, M, F + 1] -> [B * M, F + 1].
            flat = greedy_actions(model, obs.reshape(-1, obs.shape[-1]),
                                  mask.reshape(-1, mask.shape[-1]), masked)
            return np.asarray(flat).reshape(obs.shape[:-1])

        super().__init__(act, task_config, name)


def evaluate_model(model, env, args: argparse.Namespace, seeds: Sequence[int],
                   name: str) -> dict[str, float]:
    """The greedy ``model`` (masked for ``maskable_ppo``) on the held-out days."""
    task_config = env.env.task.config
    policy = SB3Policy(model, task_config, masked=args.algo == "maskable_ppo", name=name)
    return score_policy(policy, evaluation_config(env), task_config, seeds)


def build_model(args: argparse.Namespace, env):
    """The ``--algo`` learner on ``env`` with the run's hyperparameters."""
    return algo_class(args.algo)("MlpPolicy", env, n_steps=args.n_steps,
                                 batch_size=args.batch_size, n_epochs=args.n_epochs,
                                 learning_rate=args.lr, ent_coef=args.ent_coef,
                                 gamma=args.gamma, gae_lambda=args.gae_lambda, verbose=0)


def train(args: argparse.Namespace) -> list[dict[str, float]]:
    """Run ``args.iterations`` SB3 rollouts and updates; returns the printed row of each
    (``eval_return``: the deterministic policy's return on the ``--eval-seed`` episode after the
    update; line 0 has it before training), and with ``--eval-days`` the held-out evaluation
    before and after training (printed, and in ``--out``'s metrics.json)."""
    import marl_atc

    started = time.perf_counter()
    env = make_vec_env(args)
    model = build_model(args, env)
    ends = unwrap_aircraft_ends(env)
    eval_env = marl_atc.parallel_env(**env_kwargs(args))
    masked = args.algo == "maskable_ppo"

    def act(obs, mask):
        return greedy_actions(model, obs, mask, masked)

    seeds = eval_seeds(args)
    table = evaluate_baselines(eval_env, seeds) if seeds else {}
    if seeds:
        table[f"{args.algo} (untrained)"] = evaluate_model(model, eval_env, args, seeds,
                                                           args.algo)
    before = greedy_return(eval_env, act, args.eval_seed)
    print(f"iteration 0: eval_return={before:.4g}", flush=True)
    rows = []
    # the learning curve: the held-out days at iteration 0 and every --eval-every iterations
    curve = [{"iteration": 0, **table[f"{args.algo} (untrained)"]}] if seeds else []
    per_rollout = args.n_steps * env.num_envs
    for it in range(1, args.iterations + 1):
        t0 = time.perf_counter()
        # One rollout and one train() per call; the env carries on where the last call stopped.
        model.learn(total_timesteps=per_rollout, reset_num_timesteps=False,
                    log_interval=None)
        logged = model.logger.name_to_value
        row = {short: float(logged[key]) for key, short in LOSS_TERMS.items()}
        row.update(reward_per_aircraft_step=ends.pop_reward_per_aircraft_step(),
                   eval_return=greedy_return(eval_env, act, args.eval_seed),
                   agent_steps=float(model.num_timesteps),
                   iteration_s=time.perf_counter() - t0)
        rows.append(row)
        print(format_iteration(it, row), flush=True)
        if seeds and args.eval_every and it % args.eval_every == 0 and it < args.iterations:
            point = evaluate_model(model, eval_env, args, seeds, args.algo)
            curve.append({"iteration": it, **point})
            print(f"iteration {it}: held-out " + ", ".join(
                f"{k}={v:.4g}" for k, v in point.items()), flush=True)
    if seeds:
        table[args.algo] = evaluate_model(model, eval_env, args, seeds, args.algo)
        curve.append({"iteration": args.iterations, **table[args.algo]})
        print(format_evaluation(table, seeds), flush=True)
    if args.out is not None:
        write_outputs(args, [{"eval_return": before}, *rows], table, seeds, model, env,
                      time.perf_counter() - started, curve)
    env.close()
    return rows


def write_outputs(args, rows, table, seeds, model, env, wall_time_s: float,
                  curve: Sequence[dict[str, float]] = ()) -> None:
    """``args.out/metrics.json`` (the arguments, the printed rows, the held-out evaluation and
    its learning ``curve``; written atomically),
    ``args.out/model.zip`` (``model.save``; load with the ``--algo`` class's ``load``) and,
    when the reward was normalised, ``args.out/vecnormalize.pkl`` (its running statistics)."""
    from stable_baselines3.common.vec_env import VecNormalize

    out = Path(args.out)
    plain = {**args_json(args), "normalize_reward": bool(args.normalize_reward)}
    write_metrics(out, plain, rows, wall_time_s, evaluation=evaluation_json(table, seeds, curve))
    model.save(out / "model.zip")
    if isinstance(env, VecNormalize):
        env.save(str(out / "vecnormalize.pkl"))


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    """Parse ``argv`` and train, with the global generators seeded only inside the run."""
    import torch

    args = parse_args(argv)
    algo_class(args.algo)          # a missing package fails before any env is built
    torch.set_num_threads(args.num_threads)
    with seeded_global_rngs(args.seed):
        return train(args)


if __name__ == "__main__":
    main()
