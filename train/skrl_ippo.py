"""IPPO from skrl on the fixed-agent view: one MLP policy and one MLP critic shared by all slots.

skrl's own multi-agent route (``pip install -e .[skrl]``): ``wrap_env(env, "pettingzoo")`` on
``marl_atc.parallel_env(..., fixed_agents=True)``, skrl ``Model`` classes with its
``CategoricalMixin`` / ``DeterministicMixin``, a ``RandomMemory`` per slot and
``skrl.multi_agents.torch.ippo.IPPO``::

    python train/skrl_ippo.py --iterations 20                      # training traffic
    python train/skrl_ippo.py --traffic poisson --density 1 --duration-s 3600 --reward safety
    python train/skrl_ippo.py --scenario off_goal.yaml --n-slots 2 --step-limit 24 \
        --iterations 12 --rollouts 48 --lr 3e-3 --gamma 0.9        # the test: seconds

Parameter sharing: the same policy and critic objects are every slot's models (slots are
interchangeable); skrl's IPPO still keeps one memory and one Adam optimizer per slot and, at each
update, trains the shared nets on each slot's memory in turn.  The loop is skrl's
``SequentialTrainer.train`` written out (``pre_interaction``, ``act``, ``env.step``,
``record_transition``, ``post_interaction``, reset when ``env.agents`` is empty), so that each
iteration (``--rollouts`` env steps, then IPPO's update) can print its line.

What this route leaves out (the env card's "Fixed-agent view"), as SB3's plain PPO does:

* no action masks: skrl's ``CategoricalMixin`` samples all 7 actions everywhere; the env
  ignores a valid action for an empty slot or an uncontrollable aircraft;
* no per-aircraft ends: an aircraft's exit or crash is not a ``terminated`` of its slot, so
  GAE carries on into the slot's next aircraft (the episode end and, with
  ``time_limit_bootstrap``, the step limit are handled);
* no loss mask: empty slots' steps are trained on too (their reward is 0).

Each iteration prints one line: IPPO's mean policy and value losses over the slots, the mean
reward per aircraft-step of the rollout it trained on (collected by the current policy), the
greedy policy's return on the fixed evaluation episode (``--eval-seed``; line 0: before
training; only every ``--eval-every`` iterations and at the last one, nan between) and the
frames so far.  With ``--eval-days`` the greedy policy flies the held-out days before training,
at those iterations and at the end, beside the baselines (as ``train/sb3_ppo.py`` does);
``--out DIR`` writes ``DIR/metrics.json`` (arguments, rows, that evaluation; skrl's own
TensorBoard and checkpoint writing are off).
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
NAME = "skrl_ippo_mlp"
#: skrl tracking entries printed per iteration (mean over slots), under shorter names.
LOSS_TERMS = {"Loss / Policy loss": "policy_loss", "Loss / Value loss": "value_loss"}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--iterations", type=positive_int, default=10,
                   help="collect-then-update rounds")
    add_env_arguments(p, fixed_agents=True, step_limit=200)
    p.add_argument("--rollouts", type=positive_int, default=256,
                   help="env steps per update (IPPO's 'rollouts'; each has n_slots agent-steps)")
    p.add_argument("--mini-batches", type=positive_int, default=4,
                   help="minibatches per epoch (of each slot's memory)")
    p.add_argument("--learning-epochs", type=positive_int, default=4, help="passes over a batch")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--entropy-coef", type=float, default=0.01)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--lmbda", type=float, default=0.95, help="GAE lambda")
    p.add_argument("--hidden", type=positive_int, default=64, help="MLP width (2 layers)")
    add_eval_arguments(p)
    p.add_argument("--out", type=Path, default=None, help="write metrics.json here")
    add_run_arguments(p, seed_help="env and torch seed")
    args = fill_run_defaults(p.parse_args(argv))
    check_eval_arguments(p, args)
    if args.mini_batches > args.rollouts:
        p.error(f"--mini-batches ({args.mini_batches}) exceeds --rollouts ({args.rollouts})")
    return args


def build_models(observation_space, action_space, hidden: int):
    """skrl's policy (``CategoricalMixin``: logits over the 7 actions) and critic
    (``DeterministicMixin``: one value), two ``hidden``-wide tanh layers each."""
    import torch
    from skrl.models.torch import CategoricalMixin, DeterministicMixin, Model

    def mlp(n_in: int, n_out: int) -> torch.nn.Sequential:
        return torch.nn.Sequential(torch.nn.Linear(n_in, hidden), torch.nn.Tanh(),
                                   torch.nn.Linear(hidden, hidden), torch.nn.Tanh(),
                                   torch.nn.Linear(hidden, n_out))

    class Policy(CategoricalMixin, Model):
        def __init__(self):
            Model.__init__(self, observation_space=observation_space,
                           action_space=action_space, device="cpu")
            CategoricalMixin.__init__(self, unnormalized_log_prob=True)
            self.net = mlp(self.num_observations, self.num_actions)

        def compute(self, inputs, role=""):
            return self.net(inputs["observations"]), {}

    class Value(DeterministicMixin, Model):
        def __init__(self):
            Model.__init__(self, observation_space=observation_space,
                           action_space=action_space, device="cpu")
            DeterministicMixin.__init__(self)
            self.net = mlp(self.num_observations, 1)

        def compute(self, inputs, role=""):
            return self.net(inputs["observations"]), {}

    return Policy(), Value()


def build(args: argparse.Namespace):
    """The wrapped env, the IPPO agent and the shared policy for ``args``."""
    from skrl.envs.wrappers.torch import wrap_env
    from skrl.memories.torch import RandomMemory
    from skrl.multi_agents.torch.ippo import IPPO, IPPO_CFG

    import marl_atc

    pz_env = marl_atc.parallel_env(**env_kwargs(args))
    # skrl's wrapper resets with seed=skrl.config.torch.key the first time; the env is seeded
    # here instead, and the wrapper's first reset must not reseed it.
    pz_env.reset(seed=args.seed)
    env = wrap_env(pz_env, "pettingzoo")
    env._seed = None
    slots = env.possible_agents
    policy, value = build_models(env.observation_space(slots[0]), env.action_space(slots[0]),
                                 args.hidden)
    cfg = IPPO_CFG(rollouts=args.rollouts, learning_epochs=args.learning_epochs,
                   mini_batches=args.mini_batches, discount_factor=args.gamma,
                   gae_lambda=args.lmbda, learning_rate=args.lr,
                   entropy_loss_scale=args.entropy_coef,
                   # the step limit cuts flying aircraft: bootstrap them
                   time_limit_bootstrap=True,
                   # skrl 2.1.1's IPPO_CFG.expand rejects its own default {} for these
                   # ("Specified keys (set()) do not match possible agents"): give one per slot
                   **{key: {s: {} for s in slots} for key in (
                       "learning_rate_scheduler_kwargs", "observation_preprocessor_kwargs",
                       "state_preprocessor_kwargs", "value_preprocessor_kwargs")})
    # no TensorBoard files, no checkpoints: the script prints and writes its own metrics
    cfg.experiment.write_interval = 0
    cfg.experiment.checkpoint_interval = 0
    agent = IPPO(possible_agents=slots,
                 models={s: {"policy": policy, "value": value} for s in slots},
                 memories={s: RandomMemory(memory_size=args.rollouts, num_envs=1,
                                           device="cpu") for s in slots},
                 observation_spaces={s: env.observation_space(s) for s in slots},
                 state_spaces={s: env.state_space(s) for s in slots},
                 action_spaces={s: env.action_space(s) for s in slots},
                 device="cpu", cfg=cfg)
    agent.init(trainer_cfg=None)
    return env, agent, policy


def greedy_act(policy):
    """``act(obs, mask)`` for :func:`greedy_return` and :class:`SlotPolicy`: the policy's most
    likely action per slot (unmasked, as it was trained; the env ignores what it must)."""
    import torch

    def act(obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            logits, _ = policy.compute({"observations": torch.as_tensor(obs)})
        return logits.argmax(-1).numpy()

    return act


def evaluate_policy(policy, pz_env, seeds) -> dict[str, float]:
    """The greedy ``policy`` on the held-out days ``seeds`` of ``pz_env``'s settings."""
    task_config = pz_env.env.task.config
    return score_policy(SlotPolicy(greedy_act(policy), task_config, NAME),
                        evaluation_config(pz_env), task_config, seeds)


def train(args: argparse.Namespace) -> list[dict[str, float]]:
    """Run ``args.iterations`` rounds; returns the printed row of each."""
    import torch

    import marl_atc
    from marl_atc.env.fixed_agents import ACTIVE_INDEX

    started = time.perf_counter()
    env, agent, policy = build(args)
    slots = env.possible_agents
    eval_env, act = marl_atc.parallel_env(**env_kwargs(args)), greedy_act(policy)
    held_out = HeldOut(eval_env, eval_seeds(args), NAME,
                       lambda: evaluate_policy(policy, eval_env, held_out.seeds))
    held_out.start()
    before = greedy_return(eval_env, act, args.eval_seed)
    print(f"iteration 0: eval_return={before:.4g}", flush=True)
    total_steps = args.iterations * args.rollouts
    agent.enable_training_mode(True)
    obs, _ = env.reset()
    states = env.state()
    rows, step = [], 0
    for it in range(1, args.iterations + 1):
        t0 = time.perf_counter()
        reward_sum, aircraft_steps = 0.0, 0
        for _ in range(args.rollouts):
            # SequentialTrainer.train's body (skrl 2.1): the update runs in post_interaction
            # once every `rollouts` steps, i.e. at this iteration's last step.
            agent.pre_interaction(timestep=step, timesteps=total_steps)
            with torch.no_grad():
                actions, _ = agent.act(obs, states, timestep=step, timesteps=total_steps)
                next_obs, rewards, terminated, truncated, infos = env.step(actions)
                next_states = env.state()
                for s in slots:
                    if obs[s][0, ACTIVE_INDEX] > 0:
                        reward_sum += float(rewards[s].sum())
                        aircraft_steps += 1
                agent.record_transition(observations=obs, states=states, actions=actions,
                                        rewards=rewards, next_observations=next_obs,
                                        next_states=next_states, terminated=terminated,
                                        truncated=truncated, infos=infos, timestep=step,
                                        timesteps=total_steps)
            agent.post_interaction(timestep=step, timesteps=total_steps)
            step += 1
            if not env.agents:
                with torch.no_grad():
                    obs, _ = env.reset()
                    states = env.state()
            else:
                obs, states = next_obs, next_states
        row = {short: float(np.mean([agent.tracking_data[f"{key} ({s})"][-1] for s in slots]))
               for key, short in LOSS_TERMS.items()}
        agent.tracking_data.clear()     # skrl only clears it when writing TensorBoard data
        due = eval_due(it, args)
        row.update(reward_per_aircraft_step=reward_sum / aircraft_steps if aircraft_steps
                   else math.nan,
                   eval_return=greedy_return(eval_env, act, args.eval_seed) if due else math.nan,
                   frames=float(step), iteration_s=time.perf_counter() - t0)
        log_iteration(it, row, rows, held_out, due)
    finish_run(args, held_out, before, rows, time.perf_counter() - started, NAME)
    env.close()
    return rows


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    """Parse ``argv`` and train; torch draws (weights, sampling, minibatch order) come from the
    default generator seeded with ``--seed`` inside ``fork_rng``, so the caller's torch RNG
    state is left as it was."""
    import torch

    args = parse_args(argv)
    try:
        import skrl  # noqa: F401
    except ImportError as err:
        raise SystemExit(f"needs the [skrl] extra: pip install -e .[skrl]  ({err})") from err
    torch.set_num_threads(args.num_threads)
    # skrl's models, distributions and RandomMemory draw from torch's default generator (no way
    # to pass one), so it is seeded here, inside fork_rng, rather than globally for the process.
    with torch.random.fork_rng():
        torch.manual_seed(args.seed)
        return train(args)


if __name__ == "__main__":
    main()
