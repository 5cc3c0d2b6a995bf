"""Stable-Baselines3 PPO through SuperSuit on the fixed-agent view: one policy shared by all slots.

PettingZoo's own route to SB3 (needs ``pip install -e .[sb3]``): SuperSuit's
``pettingzoo_env_to_vec_env_v1`` turns the N slots of
``marl_atc.parallel_env(..., fixed_agents=True)`` into N vector-env entries and
``concat_vec_envs_v1(..., base_class="stable_baselines3")`` into an SB3 ``VecEnv``, so SB3's
single-agent PPO trains one ``MlpPolicy`` on every slot's experience (parameter sharing)::

    python train/sb3_ppo.py --iterations 20                         # training traffic
    python train/sb3_ppo.py --traffic poisson --density 1.5 --duration-s 3600
    python train/sb3_ppo.py --iterations 4 --n-steps 100 --step-limit 100 \
        --batch-size 500 --n-epochs 4                               # the test: seconds

What the route leaves out and what this script adds (the env card's "Fixed-agent view"):

* action masks: SuperSuit's vector env does not pass ``infos[slot]["action_mask"]`` to SB3 (nor
  sb3-contrib's ``MaskablePPO``), so PPO samples every action everywhere; the env ignores a
  valid action for an empty slot, and PPO's loss also trains on empty-slot steps (no loss mask);
* aircraft ends: ``AircraftEnds`` marks a slot ``done`` in the step its aircraft exits or
  crashes (``infos[slot]["ended_terminated"]``), so SB3's GAE stops that aircraft's return there
  instead of bootstrapping into the next aircraft of the slot (SB3 never resets a vector entry
  itself, so an early ``done`` changes only the advantage);
* the step limit: SuperSuit folds ``truncated`` into ``done``, so SB3 would not bootstrap a
  flying aircraft at the step limit; ``AircraftEnds`` sets SB3's
  ``info["TimeLimit.truncated"]`` from ``ended_truncated``, and SB3 bootstraps from
  ``terminal_observation``.

Each iteration is one SB3 rollout (``--n-steps`` env steps, each with N agent-steps) and one
``train()``; it prints SB3's losses, the mean reward per aircraft-step of the rollout it trained
on (collected by the current policy), the deterministic policy's return on one fixed evaluation
episode (``--eval-seed``; line 0: before training) and the agent-steps so far.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import random

import numpy as np

from marl_atc.env.train_scripts import (
    add_env_arguments,
    add_run_arguments,
    env_kwargs,
    fill_run_defaults,
    format_iteration,
    greedy_return,
    positive_int,
)

#: SB3 logger entries printed per iteration, under shorter names.
LOSS_TERMS = {"train/loss": "loss", "train/policy_gradient_loss": "policy_loss",
              "train/value_loss": "value_loss", "train/entropy_loss": "entropy_loss",
              "train/approx_kl": "approx_kl"}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--iterations", type=positive_int, default=10,
                   help="SB3 rollout-then-train rounds")
    add_env_arguments(p, fixed_agents=True, step_limit=200)
    p.add_argument("--n-steps", type=positive_int, default=200,
                   help="env steps per rollout (each has n_slots agent-steps)")
    p.add_argument("--batch-size", type=positive_int, default=1000,
                   help="agent-steps per SGD minibatch")
    p.add_argument("--n-epochs", type=positive_int, default=4, help="passes over a rollout")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--ent-coef", type=float, default=0.01)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--num-vec-envs", type=positive_int, default=1,
                   help="airspaces stepped side by side (in this process)")
    add_run_arguments(p, seed_help="env and SB3 seed")
    args = fill_run_defaults(p.parse_args(argv))
    return args


def make_vec_env(args: argparse.Namespace):
    """The SB3 ``VecEnv`` over ``--num-vec-envs`` fixed-agent airspaces, with
    ``AircraftEnds`` on top."""
    import supersuit as ss

    import marl_atc

    par_env = marl_atc.parallel_env(**env_kwargs(args))
    # Seeded here, not through SB3: PPO(seed=...) calls VecEnv.seed(), which fails on
    # SuperSuit's ConcatVecEnv ("AttributeError: 'ConcatVecEnv' object has no attribute 'seed'",
    # supersuit 3.11 + SB3 2.9); later unseeded resets continue this env's generator.
    par_env.reset(seed=args.seed)
    vec = ss.pettingzoo_env_to_vec_env_v1(par_env)
    # num_cpus=0: all airspaces in this process (SuperSuit's multiprocessing needs picklable
    # env constructors and buys nothing at the test's size).
    vec = ss.concat_vec_envs_v1(vec, args.num_vec_envs, num_cpus=0,
                                base_class="stable_baselines3")
    return _aircraft_ends_class()(vec)


def _aircraft_ends_class():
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

    return AircraftEnds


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


def train(args: argparse.Namespace) -> list[dict[str, float]]:
    """Run ``args.iterations`` SB3 rollouts and updates; returns the printed row of each
    (``eval_return``: the deterministic policy's return on the ``--eval-seed`` episode after the
    update; line 0 has it before training)."""
    from stable_baselines3 import PPO

    import marl_atc

    env = make_vec_env(args)
    model = PPO("MlpPolicy", env, n_steps=args.n_steps, batch_size=args.batch_size,
                n_epochs=args.n_epochs, learning_rate=args.lr, ent_coef=args.ent_coef,
                gamma=args.gamma, verbose=0)
    eval_env = marl_atc.parallel_env(**env_kwargs(args))

    def act(obs, mask):
        # SB3 has no masks; the env ignores a valid action for an empty slot.
        return model.predict(obs, deterministic=True)[0]

    before = greedy_return(eval_env, act, args.eval_seed)
    print(f"iteration 0: eval_return={before:.4g}", flush=True)
    rows = []
    per_rollout = args.n_steps * env.num_envs
    for it in range(1, args.iterations + 1):
        # One rollout and one train() per call; the env carries on where the last call stopped.
        model.learn(total_timesteps=per_rollout, reset_num_timesteps=False,
                    log_interval=None)
        logged = model.logger.name_to_value
        row = {short: float(logged[key]) for key, short in LOSS_TERMS.items()}
        row.update(reward_per_aircraft_step=env.pop_reward_per_aircraft_step(),
                   eval_return=greedy_return(eval_env, act, args.eval_seed),
                   agent_steps=float(model.num_timesteps))
        rows.append(row)
        print(format_iteration(it, row), flush=True)
    env.close()
    return rows


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    """Parse ``argv`` and train, with the global generators seeded only inside the run."""
    import torch

    args = parse_args(argv)
    torch.set_num_threads(args.num_threads)
    with seeded_global_rngs(args.seed):
        return train(args)


if __name__ == "__main__":
    main()
