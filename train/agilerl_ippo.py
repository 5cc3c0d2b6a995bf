"""IPPO from AgileRL on the fixed-agent view: an actor and a critic of AgileRL's per slot.

AgileRL 2.58 pins ``pettingzoo<1.27`` (1.26.1) and ``tensordict==0.13.0``, which this project's
pins (``pettingzoo>=1.27,<1.28``, ``torchrl==0.15.0`` with ``tensordict>=0.15.2``) exclude, so it
runs from a separate virtual environment holding AgileRL with its own pins and this package
installed without its dependencies (the simulator and the PettingZoo env import neither TorchRL
nor TensorDict; on PettingZoo 1.26, which has no env registry, ``marl_atc.env`` registers
nothing; docs/separate_envs.md)::

    python3.11 -m venv /tmp/agilerl-venv
    /tmp/agilerl-venv/bin/pip install torch==2.13.0            # the CPU build, first
    /tmp/agilerl-venv/bin/pip install torch==2.13.0 agilerl==2.58.0 peft==0.21.0 \
        transformers==5.14.1 pytest pytest-xdist
    /tmp/agilerl-venv/bin/pip install --no-deps -e .           # marl_atc, no torchrl

    /tmp/agilerl-venv/bin/python train/agilerl_ippo.py --iterations 20     # training traffic
    /tmp/agilerl-venv/bin/python train/agilerl_ippo.py --scenario off_goal.yaml --n-slots 2 \
        --step-limit 24 --iterations 20 --learn-step 48 --batch-size 24 --update-epochs 8 \
        --lmbda 0.8 --entropy-coef 0 --lr 3e-3 --gamma 0.9 --eval-days 3    # the test: seconds

``agilerl.algorithms`` imports ``peft`` (and it ``transformers``) whatever the algorithm, but
AgileRL lists them only in its LLM extras: the pins above are those extras' own.  Leave out
AgileRL's ``[cpu]`` extra: it pins ``torch<2.12``.  The route is AgileRL's own:
``agilerl.algorithms.IPPO`` built from the view's spaces, and ``PzDummyVecEnv`` (AgileRL's
one-env vectorised wrapper, the one ``train_multi_agent_on_policy`` puts round a plain
``ParallelEnv``).  Each slot has its own actor and critic, trained on its own steps: no parameter
sharing.  AgileRL would share one actor and critic among ``slot_0`` ... ``slot_{N-1}`` (it groups
agents by the name before the last ``_``), but 2.58's ``IPPO.learn`` misaligns the samples of a
group of several agents (:func:`agent_ids`), so the slots reach AgileRL as ``slot0`` ... .  The
loop is ``train_multi_agent_on_policy``'s inner loop written out (``get_action``, ``env.step``,
the per-agent lists of states, actions, log-probs, rewards, dones and values, then ``learn``)
without its evolutionary population, so that each iteration (``--learn-step`` env steps, then
IPPO's update) can print its line.

What this route leaves out, as skrl's and SB3's plain PPO do:

* no action masks: AgileRL's IPPO samples with the ``action_mask`` of ``infos`` but its
  ``learn`` recomputes the log-probabilities without it, so a masked rollout's ratios are off;
  the script hands ``get_action`` no infos, and the env ignores a valid action for an empty slot
  or an uncontrollable aircraft;
* no per-aircraft ends: an aircraft's exit or crash is not a ``terminated`` of its slot, so GAE
  carries on into the slot's next aircraft (the episode end is handled; the step limit's
  truncation is treated as an end, AgileRL's IPPO does not bootstrap it);
* no loss mask: empty slots' steps are trained on too (their reward is 0).

Each iteration prints one line: IPPO's policy and value losses (AgileRL's metrics, the mean
over slots: summed over minibatches and divided by samples times epochs, hence small), the mean
reward per aircraft-step of the rollout it trained on, the greedy policy's return on the fixed
evaluation episode (``--eval-seed``; line 0: before training; only every ``--eval-every``
iterations and at the last one, nan between) and the frames so far.  With ``--eval-days`` the
greedy policy flies the held-out days before training, at those iterations and at the end,
beside the baselines; ``--out DIR`` writes ``DIR/metrics.json``.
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

#: The learner's name in the held-out table.
NAME = "agilerl_ippo_mlp"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--iterations", type=positive_int, default=10,
                   help="collect-then-update rounds")
    add_env_arguments(p, fixed_agents=True, step_limit=200)
    p.add_argument("--learn-step", type=positive_int, default=256,
                   help="env steps per update (IPPO's learn_step; each has n_slots agent-steps)")
    p.add_argument("--batch-size", type=positive_int, default=64,
                   help="minibatch size (agent-steps)")
    p.add_argument("--update-epochs", type=positive_int, default=4, help="passes over a batch")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--entropy-coef", type=float, default=0.01)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--lmbda", type=float, default=0.95, help="GAE lambda")
    p.add_argument("--hidden", type=positive_int, default=64,
                   help="width of the encoder's and the heads' hidden layer")
    add_eval_arguments(p)
    p.add_argument("--out", type=Path, default=None, help="write metrics.json here")
    add_run_arguments(p, seed_help="env, numpy and torch seed")
    args = fill_run_defaults(p.parse_args(argv))
    check_eval_arguments(p, args)
    return args


def agent_ids(slots) -> dict[str, str]:
    """AgileRL's name of each slot: ``slot_3`` -> ``slot3``.  AgileRL groups ``slot_0`` ...
    ``slot_{N-1}`` (the name before the last ``_``) into one group with a shared actor and
    critic, and 2.58's ``IPPO.learn`` then misaligns a group of several agents: it concatenates
    their observations and actions agent-major but reshapes their log-probabilities, advantages
    and returns time-major (docs/separate_envs.md).  Names without ``_`` make each slot a group
    of one: its own actor and critic, learning from its own steps."""
    return {s: s.replace("_", "") for s in slots}


def build(args: argparse.Namespace):
    """The fixed-agent view, it in ``PzDummyVecEnv``, the IPPO agent for ``args`` and the
    slots' AgileRL names (:func:`agent_ids`)."""
    from agilerl.algorithms import IPPO
    from agilerl.vector import PzDummyVecEnv

    import marl_atc

    pz_env = marl_atc.parallel_env(**env_kwargs(args))
    names = agent_ids(pz_env.possible_agents)
    hidden = {"hidden_size": [args.hidden]}
    agent = IPPO(observation_spaces=[pz_env.observation_space(s) for s in names],
                 action_spaces=[pz_env.action_space(s) for s in names],
                 agent_ids=list(names.values()),
                 net_config={"encoder_config": dict(hidden), "head_config": dict(hidden)},
                 batch_size=args.batch_size, lr=args.lr, learn_step=args.learn_step,
                 gamma=args.gamma, gae_lambda=args.lmbda, ent_coef=args.entropy_coef,
                 update_epochs=args.update_epochs, device="cpu")
    return pz_env, PzDummyVecEnv(pz_env), agent, names


def greedy_act(agent, names: dict[str, str]):
    """``act(obs, mask)`` for :func:`greedy_return` and :class:`SlotPolicy`: each slot's actor's
    most likely action (unmasked, as it was trained; the env ignores what it must).  ``obs`` is
    ``[..., n_slots, obs_dim]``."""
    import torch

    actors = [agent.actors[name] for name in names.values()]

    def act(obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(obs, dtype=torch.float32)
        rows = x.reshape(-1, *x.shape[-2:])      # [B, n_slots, obs_dim]
        with torch.no_grad():
            best = [actor.head_net.wrapped(actor.extract_features(rows[:, m])).argmax(-1)
                    for m, actor in enumerate(actors)]
        return torch.stack(best, dim=-1).reshape(x.shape[:-1]).numpy()

    return act


def evaluate_policy(agent, names, pz_env, seeds) -> dict[str, float]:
    """The greedy ``agent`` on the held-out days ``seeds`` of ``pz_env``'s settings."""
    task_config = pz_env.env.task.config
    return score_policy(SlotPolicy(greedy_act(agent, names), task_config, NAME),
                        evaluation_config(pz_env), task_config, seeds)


def collect(agent, env, names: dict[str, str], obs, done, steps: int):
    """``steps`` env steps of ``agent`` on the vectorised ``env`` from ``obs`` (``done``: the
    flags of the step that led there), in the 8-tuple ``IPPO.learn`` takes, keyed by the
    AgileRL ``names``; returns it, the next ``obs`` and ``done``, and the reward summed over
    live aircraft with their number of steps."""
    from marl_atc.env.fixed_agents import ACTIVE_INDEX

    fields = ("states", "actions", "log_probs", "rewards", "dones", "values")
    batch = {field: {name: [] for name in names.values()} for field in fields}
    reward_sum, aircraft_steps = 0.0, 0
    for _ in range(steps):
        # no infos: no action masks (the module docstring says why)
        action, log_prob, _, value = agent.get_action(
            obs={names[s]: o for s, o in obs.items()}, infos=None)
        next_obs, reward, terminated, truncated, _ = env.step(
            {s: action[name] for s, name in names.items()})
        for s, name in names.items():
            for field, item in zip(fields, (obs[s], action[name], log_prob[name], reward[s],
                                            done[s], value[name]), strict=True):
                batch[field][name].append(item)
            if obs[s][0, ACTIVE_INDEX] > 0:
                reward_sum += float(reward[s][0])
                aircraft_steps += 1
        obs = next_obs   # PzDummyVecEnv has reset an ended episode already
        done = {s: np.logical_or(terminated[s], truncated[s]).astype(float) for s in names}
    experiences = (*(batch[field] for field in fields), {names[s]: o for s, o in obs.items()},
                   {names[s]: d for s, d in done.items()})
    return experiences, obs, done, reward_sum, aircraft_steps


def train(args: argparse.Namespace) -> list[dict[str, float]]:
    """Run ``args.iterations`` rounds; returns the printed row of each."""
    import marl_atc

    started = time.perf_counter()
    pz_env, env, agent, names = build(args)
    eval_env, act = marl_atc.parallel_env(**env_kwargs(args)), greedy_act(agent, names)
    held_out = HeldOut(eval_env, eval_seeds(args), NAME,
                       lambda: evaluate_policy(agent, names, eval_env, held_out.seeds))
    held_out.start()
    before = greedy_return(eval_env, act, args.eval_seed)
    print(f"iteration 0: eval_return={before:.4g}", flush=True)
    obs, _ = env.reset(seed=args.seed)
    done = {s: np.zeros(1) for s in names}
    rows, frames = [], 0
    for it in range(1, args.iterations + 1):
        t0 = time.perf_counter()
        agent.set_training_mode(True)
        experiences, obs, done, reward_sum, aircraft_steps = collect(agent, env, names, obs,
                                                                     done, args.learn_step)
        frames += args.learn_step
        agent.learn(experiences)
        row = {key: float(np.mean([agent.metrics.get_mean(key, name) for name in names.values()]))
               for key in ("policy_loss", "value_loss")}
        agent.metrics.clear()
        due = eval_due(it, args)
        row.update(reward_per_aircraft_step=reward_sum / aircraft_steps if aircraft_steps
                   else math.nan,
                   eval_return=greedy_return(eval_env, act, args.eval_seed) if due else math.nan,
                   frames=float(frames), iteration_s=time.perf_counter() - t0)
        log_iteration(it, row, rows, held_out, due)
    finish_run(args, held_out, before, rows, time.perf_counter() - started, NAME)
    env.close()
    return rows


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    """Parse ``argv`` and train; the torch draws (weights, sampling) and numpy's global ones
    (AgileRL shuffles minibatches with ``np.random.shuffle``) come from ``--seed``, and the
    caller's torch and numpy RNG states are left as they were."""
    args = parse_args(argv)
    try:
        import agilerl  # noqa: F401
        import torch
    except ImportError as err:
        raise SystemExit("needs AgileRL, in its own venv (see this script's docstring and "
                         f"docs/separate_envs.md)  ({err})") from err
    torch.set_num_threads(args.num_threads)
    np_state = np.random.get_state()
    try:
        with torch.random.fork_rng():
            torch.manual_seed(args.seed)
            np.random.seed(args.seed)
            return train(args)
    finally:
        np.random.set_state(np_state)


if __name__ == "__main__":
    main()
