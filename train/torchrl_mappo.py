"""Multi-agent PPO from TorchRL on the fixed-agent view: one MLP or GAT policy shared by all slots.

TorchRL's own multi-agent PPO recipe (``PettingZooWrapper``, ``MultiAgentMLP``, ``ClipPPOLoss``,
``GAE``, a collector: ``SyncDataCollector``, ``Collector`` since torchrl 0.13) on
``marl_atc.parallel_env(..., fixed_agents=True)``, as a TorchRL user would write it; no extra
package (torchrl is a dependency)::

    python train/torchrl_mappo.py --iterations 20                   # training traffic, MAPPO
    python train/torchrl_mappo.py --critic local                    # IPPO: per-slot critic
    python train/torchrl_mappo.py --traffic poisson --density 1.5 --duration-s 3600
    python train/torchrl_mappo.py --iterations 4 --frames-per-batch 400 --step-limit 100 \
        --minibatch-size 100 --num-epochs 4                         # the test: seconds
    python train/torchrl_mappo.py --policy gat --out runs/torchrl_gat   # the project's GAT

``--policy gat`` (or ``gcn``, ``edge_gat``) trains the project's own graph actor-critic
(``marl_atc.models``, the default ``ModelConfig`` with that layer) in the same recipe, through
:mod:`marl_atc.rl.graph_policy`: the nets read the slot observations, rebuild the aircraft graph
from the own positions, and skip empty slots; the critic is the project's graph critic (each
aircraft's value from its own and its neighbours' observations), so ``--critic local`` is the
MLP's option only.  A graph policy's ``DIR/checkpoint.pt`` is in the project's checkpoint
format, which ``marl_atc.baselines.checkpoint.load_actor`` (hence the project's evaluation)
reads.

What the recipe adapts to this env (the env card's "Fixed-agent view"):

* the action mask: the wrapper reads ``infos[slot]["action_mask"]`` into
  ``("slot", "action_mask")``; the policy is a ``MaskedCategorical`` over it, so an empty slot
  always takes no-op (log-prob 0: no policy gradient from it);
* empty slots: the loss is a mean over occupied slots only (``loss_mask_key``, from the
  observation's ``active`` flag), so value and entropy terms see aircraft, not padding;
* aircraft ends: a slot stays alive when its aircraft exits or crashes, so the slot's
  ``("next", "slot", "terminated"/"done")`` are or-ed with ``info.ended_terminated`` before GAE:
  an aircraft's return stops at its end (the per-aircraft objective) instead of flowing into the
  next aircraft of the slot; at the step limit the wrapper's ``truncated`` bootstraps.

The MLP critic is centralised (MAPPO, all slots' observations) unless ``--critic local`` (IPPO).
``--normalize-reward`` divides the rewards by a running estimate of the discounted return's
spread before GAE (SB3's ``VecNormalize`` on the reward only, as ``train/sb3_ppo.py --algo
maskable_ppo`` does); the actor's and the critic's gradients are clipped apart.  On Poisson 1x
days with ``--reward safety`` it learns with (results/third-party/README.md has the run)::

    python train/torchrl_mappo.py --traffic poisson --density 1 --duration-s 3600 \
        --reward safety --critic local --normalize-reward --lmbda 0.5 --lr 1e-3 \
        --frames-per-batch 256 --minibatch-size 16 --num-epochs 10 --entropy-coef 0 \
        --iterations 100 --eval-every 10 --out runs/torchrl_mappo_ref

Each iteration prints one line: PPO's mean losses over the iteration's minibatches, the mean
reward per aircraft-step of the batch it trained on (collected by the current policy, the env's
reward before any scaling), the mean return of episodes that ended in the batch (summed over
slots; nan if none), the greedy policy's return on one fixed evaluation episode
(``--eval-seed``; line 0: before training; the same traffic each time, so it moves with the
policy only; flown every ``--eval-every`` iterations and after the last one, nan between: a
Poisson hour costs as much as an iteration), frames so far and the update's seconds.  With
``--eval-days`` (default 5) the greedy policy flies the held-out days before training, at those
iterations and at the end, beside the no-action, random, nominal and MVP baselines on the same
days (the evaluation of ``train/sb3_ppo.py``, shared through ``marl_atc.env.train_scripts``).
``--out DIR`` writes ``DIR/metrics.json`` (the arguments, the printed rows and that evaluation,
which ``train/plot_third_party.py`` plots) and, for a graph policy, ``DIR/checkpoint.pt``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path

from marl_atc.env.train_scripts import (
    HeldOut,
    SlotPolicy,
    add_env_arguments,
    add_eval_arguments,
    add_run_arguments,
    args_json,
    check_eval_arguments,
    env_kwargs,
    eval_due,
    eval_seeds,
    evaluation_config,
    fill_run_defaults,
    format_iteration,
    greedy_return,
    positive_int,
    score_policy,
    write_metrics,
)

GROUP = "slot"
ACTIVE_KEY = (GROUP, "active")
LOG_PROB_KEY = (GROUP, "action_log_prob")
ADVANTAGE_KEY = (GROUP, "advantage")
LOSS_TERMS = ("loss_objective", "loss_critic", "loss_entropy")
#: ``--policy`` values: the MLP, or a graph layer of ``marl_atc.models`` (``MODEL_LAYERS``, kept
#: literal so that ``--help`` imports no torch).
POLICIES = ("mlp", "gat", "gcn", "edge_gat")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--iterations", type=positive_int, default=10,
                   help="collect-then-train rounds")
    add_env_arguments(p, fixed_agents=True, step_limit=200)
    p.add_argument("--frames-per-batch", type=positive_int, default=2000,
                   help="env steps collected per iteration (each has n_slots agent-steps)")
    p.add_argument("--minibatch-size", type=positive_int, default=200,
                   help="env steps per SGD minibatch")
    p.add_argument("--num-epochs", type=positive_int, default=4, help="passes over a batch")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--clip-epsilon", type=float, default=0.2)
    p.add_argument("--entropy-coef", type=float, default=0.01)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--lmbda", type=float, default=0.95, help="GAE lambda")
    p.add_argument("--max-grad-norm", type=float, default=1.0,
                   help="clip the actor's and the critic's gradient norms (each on its own)")
    p.add_argument("--normalize-reward", action="store_true",
                   help="divide the rewards by a running estimate of the discounted return's "
                        "spread (SB3's VecNormalize, reward only, unclipped) before GAE")
    p.add_argument("--policy", choices=POLICIES, default="mlp",
                   help="the MLP, or the project's graph actor-critic with this layer")
    p.add_argument("--hidden", type=positive_int, default=64,
                   help="MLP width (2 layers; --policy mlp)")
    p.add_argument("--critic", choices=["centralised", "local"], default="centralised",
                   help="--policy mlp: MAPPO (critic sees every slot) or IPPO (its own slot)")
    add_eval_arguments(p)
    p.add_argument("--out", type=Path, default=None,
                   help="write metrics.json (and a graph policy's checkpoint.pt) here")
    add_run_arguments(p, seed_help="env and torch seed")
    args = fill_run_defaults(p.parse_args(argv))
    check_eval_arguments(p, args)
    if args.policy != "mlp" and args.critic == "local":
        p.error(f"--critic local is the MLP's IPPO option; --policy {args.policy}'s critic is "
                "the project's graph critic (each aircraft and its neighbours)")
    if args.minibatch_size > args.frames_per_batch:
        p.error(f"--minibatch-size ({args.minibatch_size}) exceeds --frames-per-batch "
                f"({args.frames_per_batch})")
    return args


def graph_model(args: argparse.Namespace):
    """The ``ModelConfig`` of a graph ``--policy``: the project's default net with that layer."""
    from marl_atc.models import ModelConfig

    return ModelConfig(layer=args.policy)


def build(args: argparse.Namespace):
    """The wrapped env, the sampling policy, the PPO loss (with its GAE), and the policy's and
    the critic's bare networks (slot observations ``[..., N, F + 1]`` in, ``[..., N, 7]`` logits
    / ``[..., N, 1]`` values out) for ``args``."""
    import torch
    from torchrl.envs import PettingZooWrapper
    from torchrl.modules import MultiAgentMLP
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    import marl_atc
    from marl_atc.rl.graph_policy import SlotGraphNet, slot_actor, slot_critic

    pz_env = marl_atc.parallel_env(**env_kwargs(args))
    env = PettingZooWrapper(env=pz_env, seed=args.seed)
    n_agents = len(env.group_map[GROUP])
    obs_dim = env.observation_spec[GROUP, "observation"].shape[-1]
    n_actions = env.full_action_spec[GROUP, "action"].space.n

    def mlp(n_out: int, centralised: bool) -> MultiAgentMLP:
        # share_params=True: one network for every slot (slots are interchangeable).
        return MultiAgentMLP(n_agent_inputs=obs_dim, n_agent_outputs=n_out, n_agents=n_agents,
                             centralised=centralised, share_params=True, depth=2,
                             num_cells=args.hidden, activation_class=torch.nn.Tanh)

    if args.policy == "mlp":
        logits_net = mlp(n_actions, centralised=False)
        value_net = mlp(1, centralised=args.critic == "centralised")
    else:
        # The project's nets, built by its own factory; the env's airspace undoes the own
        # features' normalisation when the wrapper rebuilds the aircraft graph.
        model, air = graph_model(args), pz_env.config.airspace
        logits_net = SlotGraphNet.build(obs_dim, n_actions, model, air)
        value_net = SlotGraphNet.build(obs_dim, 1, model, air)
    policy = slot_actor(logits_net, GROUP, log_prob_key=LOG_PROB_KEY)
    critic = slot_critic(value_net, GROUP)
    loss = ClipPPOLoss(policy, critic, clip_epsilon=args.clip_epsilon,
                       entropy_coeff=args.entropy_coef, normalize_advantage=False)
    loss.set_keys(reward=(GROUP, "reward"), action=(GROUP, "action"),
                  sample_log_prob=LOG_PROB_KEY, value=(GROUP, "state_value"),
                  done=(GROUP, "done"), terminated=(GROUP, "terminated"),
                  advantage=ADVANTAGE_KEY, value_target=(GROUP, "value_target"))
    loss.loss_mask_key = ACTIVE_KEY
    loss.make_value_estimator(ValueEstimators.GAE, gamma=args.gamma, lmbda=args.lmbda)
    return env, policy, loss, logits_net, value_net


def greedy_act(logits_net):
    """``act(obs, mask)`` for :func:`greedy_return`: the most likely allowed action per slot."""
    import torch

    def act(obs, mask):
        with torch.no_grad():
            logits = logits_net(torch.as_tensor(obs))
        return logits.masked_fill(~torch.as_tensor(mask), -torch.inf).argmax(-1).numpy()

    return act


def mark_aircraft_ends(batch) -> None:
    """Per-aircraft episode bounds for GAE, and the occupied-slot loss mask, in place.

    ``ended_terminated`` (an exit or crash in the step) becomes the slot's ``terminated`` and
    ``done``: no bootstrap into the empty slot or the next aircraft.  ``("slot", "active")``
    [T, N] marks slots that held an aircraft at the step's start.
    """
    from marl_atc.env.fixed_agents import ACTIVE_INDEX

    ended = batch["next", GROUP, "info", "ended_terminated"].bool().unsqueeze(-1)
    for key in ("terminated", "done"):
        batch["next", GROUP, key] = batch["next", GROUP, key] | ended
    batch[ACTIVE_KEY] = batch[GROUP, "observation"][..., ACTIVE_INDEX] > 0


def batch_returns(batch) -> tuple[float, float]:
    """Mean reward per aircraft-step, and the mean summed-over-slots return of the episodes
    that ended in ``batch`` (nan if none did)."""
    import torch

    reward = batch["next", GROUP, "reward"].squeeze(-1)           # [T, N]
    active = batch[ACTIVE_KEY]
    per_step = float(reward[active].mean()) if active.any() else math.nan
    # Per-episode sums: cumulative reward since the last episode end, read at each end.
    step_sum = reward.sum(-1)
    ends = batch["next", "done"].squeeze(-1)
    returns, acc = [], 0.0
    for r, end in zip(step_sum.tolist(), ends.tolist(), strict=True):
        acc += r
        if end:
            returns.append(acc)
            acc = 0.0
    # The first episode of a batch may have started in the previous one: its sum is partial.
    if returns and not bool(batch["done"][0]):
        returns = returns[1:]
    return per_step, float(torch.tensor(returns).mean()) if returns else math.nan


class ReturnScale:
    """SB3's ``VecNormalize`` reward scheme for a batch ``[T, N]`` of slot rewards: each slot's
    discounted return is tracked across batches (reset at its aircraft's end and at episode
    ends), a running variance is kept over the occupied slots' returns, and the rewards are
    divided by its square root (not centred, not clipped: a crash stays five LoS' worth)."""

    def __init__(self, gamma: float, n_slots: int, epsilon: float = 1e-8):
        import torch

        self.gamma, self.epsilon = gamma, epsilon
        self.returns = torch.zeros(n_slots, dtype=torch.float64)
        self.count, self.mean, self.var = 1e-4, 0.0, 1.0

    def __call__(self, reward, active, reset):
        """``reward / sqrt(var)`` after updating the statistics with this batch; ``active``
        [T, N] marks occupied slots, ``reset`` [T, N] the steps after which a slot's return
        restarts."""
        import torch

        seen = []
        for t in range(reward.shape[0]):
            self.returns = self.gamma * self.returns + reward[t].double()
            seen.append(self.returns[active[t]])
            self.returns = torch.where(reset[t], 0.0, self.returns)
        values = torch.cat(seen)
        if values.numel():
            # parallel (Chan et al.) update of the running mean and variance
            n, mean, var = values.numel(), float(values.mean()), float(values.var(False))
            delta, total = mean - self.mean, self.count + n
            m2 = self.var * self.count + var * n + delta ** 2 * self.count * n / total
            self.mean, self.var, self.count = self.mean + delta * n / total, m2 / total, total
        return reward / math.sqrt(self.var + self.epsilon)


def learner_name(args: argparse.Namespace) -> str:
    """The learner's name in the held-out table: ``torchrl_mappo_<policy>`` (centralised critic,
    every graph policy) or ``torchrl_ippo_mlp`` (``--critic local``)."""
    algo = "ippo" if args.policy == "mlp" and args.critic == "local" else "mappo"
    return f"torchrl_{algo}_{args.policy}"


def evaluate_net(logits_net, pz_env, seeds, name: str) -> dict[str, float]:
    """The greedy ``logits_net`` (masked argmax) on the held-out days ``seeds`` of the
    fixed-agent view ``pz_env``'s settings."""
    task_config = pz_env.env.task.config
    policy = SlotPolicy(greedy_act(logits_net), task_config, name)
    return score_policy(policy, evaluation_config(pz_env), task_config, seeds)


def _clip_each(loss, max_norm: float) -> None:
    # The actor and the critic are clipped apart: one joint norm would let the critic's
    # gradient (returns of hundreds under --reward safety) shrink the actor's step to nothing.
    import torch

    for params in (loss.actor_network_params, loss.critic_network_params):
        torch.nn.utils.clip_grad_norm_(list(params.values(True, True)), max_norm)


def train(args: argparse.Namespace) -> list[dict[str, float]]:
    """Run ``args.iterations`` rounds; returns the printed row of each (``eval_return``: the
    greedy policy's return on the ``--eval-seed`` episode after the round's update, at the
    :func:`eval_due` iterations only, nan between them; line 0 has it before training).  With
    ``--eval-days`` the greedy policy also flies the held-out days before training, at those
    iterations and at the end, beside the baselines (printed, and in ``--out``'s
    metrics.json)."""
    import torch
    from torchrl.collectors import Collector
    from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement

    import marl_atc
    from marl_atc.training.losses import masked_normalize

    env, policy, loss, logits_net, value_net = build(args)
    started = time.perf_counter()
    eval_env, act = marl_atc.parallel_env(**env_kwargs(args)), greedy_act(logits_net)
    name = learner_name(args)
    held_out = HeldOut(eval_env, eval_seeds(args), name,
                       lambda: evaluate_net(logits_net, eval_env, held_out.seeds, name))
    held_out.start()
    before = greedy_return(eval_env, act, args.eval_seed)
    print(f"iteration 0: eval_return={before:.4g}", flush=True)
    # The policy is feed-forward: no recurrent-state transforms to add to the env (False also
    # silences torchrl 0.15's warning about the default changing in 0.16).
    collector = Collector(env, policy, frames_per_batch=args.frames_per_batch,
                          total_frames=args.frames_per_batch * args.iterations,
                          auto_register_policy_transforms=False)
    # Minibatch indices come from the buffer's own seeded generator.
    buffer = ReplayBuffer(storage=LazyTensorStorage(args.frames_per_batch),
                          sampler=SamplerWithoutReplacement(), batch_size=args.minibatch_size,
                          generator=torch.Generator().manual_seed(args.seed))
    optim = torch.optim.Adam(loss.parameters(), lr=args.lr)
    scale = ReturnScale(args.gamma, len(env.group_map[GROUP])) if args.normalize_reward \
        else None
    n_minibatches = max(1, args.frames_per_batch // args.minibatch_size)
    rows, frames = [], 0
    counters = {"episodes": 0, "aircraft_steps": 0}
    for it, batch in enumerate(collector, start=1):
        t0 = time.perf_counter()
        mark_aircraft_ends(batch)
        per_step, episode_return = batch_returns(batch)     # the env's reward, before scaling
        if scale is not None:
            reward_key = ("next", GROUP, "reward")
            reset = batch["next", GROUP, "done"].squeeze(-1) \
                | batch["next", "done"].expand(batch[ACTIVE_KEY].shape)
            batch[reward_key] = scale(batch[reward_key].squeeze(-1), batch[ACTIVE_KEY],
                                      reset).unsqueeze(-1).to(batch[reward_key].dtype)
        with torch.no_grad():
            loss.value_estimator(batch, params=loss.critic_network_params,
                                 target_params=loss.target_critic_network_params)
        # Standardised over occupied slots (ClipPPOLoss's own option would count empty ones):
        # crashes (-100) would otherwise swamp the +-0.1 goal-shaping advantages.
        batch[ADVANTAGE_KEY] = masked_normalize(batch[ADVANTAGE_KEY], batch[ACTIVE_KEY])
        buffer.extend(batch.reshape(-1))
        sums = dict.fromkeys(LOSS_TERMS, 0.0)
        for _ in range(args.num_epochs):
            for _ in range(n_minibatches):
                terms = loss(buffer.sample())
                total = sum(terms[k] for k in LOSS_TERMS)
                total.backward()
                _clip_each(loss, args.max_grad_norm)
                optim.step()
                optim.zero_grad()
                for k in LOSS_TERMS:   # detached: float() of a graph tensor warns
                    sums[k] += float(terms[k].detach())
        collector.update_policy_weights_()
        frames += batch.numel()
        counters["episodes"] += int(batch["next", "done"].sum())
        counters["aircraft_steps"] += int(batch[ACTIVE_KEY].sum())
        due = eval_due(it, args)
        row = {k: v / (args.num_epochs * n_minibatches) for k, v in sums.items()}
        row.update(reward_per_aircraft_step=per_step, episode_return_mean=episode_return,
                   eval_return=greedy_return(eval_env, act, args.eval_seed) if due else math.nan,
                   frames=float(frames), update_s=time.perf_counter() - t0)
        rows.append(row)
        print(format_iteration(it, row), flush=True)
        if due:
            held_out.point(it)
    collector.shutdown()
    held_out.finish()
    if args.out is not None:
        counters.update(frames=frames, updates=len(rows) * args.num_epochs * n_minibatches,
                        wall_time_s=time.perf_counter() - started)
        write_outputs(args, [{"eval_return": before}, *rows], eval_env, logits_net, value_net,
                      optim, counters, held_out.json())
    return rows


def write_outputs(args, rows, pz_env, logits_net, value_net, optim, counters,
                  evaluation=None) -> None:
    """``args.out/metrics.json`` (written atomically): the arguments, the learner's name, the
    wall time, the printed rows (row 0: the return before training) and the held-out
    ``evaluation`` block (:func:`evaluation_json`, which ``train/plot_third_party.py``
    plots); for a graph policy also ``args.out/checkpoint.pt``, a ``marl_atc`` checkpoint
    (format 1) of the trained nets, which ``load_actor`` and the project's evaluation read."""
    import torch

    out = Path(args.out)
    plain = args_json(args)
    write_metrics(out, plain, rows, counters["wall_time_s"], learner_name(args), evaluation)
    if args.policy == "mlp":
        return
    from marl_atc.checkpoint import save_checkpoint, training_checkpoint

    # pz_env: a PettingZoo env of the run's settings (its observation spec and airspace).
    config = {"variant": f"torchrl_mappo_{args.policy}", "obs": pz_env.obs.to_dict(),
              "model": dataclasses.asdict(graph_model(args)),
              "sim": {"airspace": dataclasses.asdict(pz_env.config.airspace)},
              "torchrl_mappo": plain}
    state = training_checkpoint(
        actor=logits_net.net.state_dict(), critic=value_net.net.state_dict(),
        optimizer=optim.state_dict(), rng={"torch": torch.get_rng_state()}, config=config,
        counters=counters,
        actor_spec={"obs_dim": logits_net.net.obs_dim, "n_actions": logits_net.net.out_dim})
    save_checkpoint(out / "checkpoint.pt", state)


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    """Parse ``argv`` and train; torch draws (weights, sampling) come from a generator seeded
    with ``--seed`` inside ``fork_rng``, so the caller's torch RNG state is left as it was."""
    import torch

    args = parse_args(argv)
    torch.set_num_threads(args.num_threads)
    # TorchRL's modules and distributions draw from torch's default generator (no way to pass
    # one), so it is seeded here, inside fork_rng, rather than globally for the process.
    with torch.random.fork_rng():
        torch.manual_seed(args.seed)
        return train(args)


if __name__ == "__main__":
    main()
