"""MAPPO (or IPPO) from BenchMARL on the fixed-agent view: a BenchMARL ``Experiment`` on a task
class of this env.

BenchMARL 1.5.2 requires ``torchrl>=0.10,<0.12`` (resolves to torchrl 0.11.1 and tensordict
0.11.0), which this project's ``torchrl==0.15.0`` and ``tensordict>=0.15.2,<0.16`` exclude, so it
runs from a separate virtual environment holding BenchMARL with its own TorchRL and this package
installed without its dependencies (the simulator and the PettingZoo env import neither TorchRL
nor TensorDict; docs/separate_envs.md)::

    python3.11 -m venv /tmp/benchmarl-venv
    /tmp/benchmarl-venv/bin/pip install torch==2.13.0            # the CPU build, first
    /tmp/benchmarl-venv/bin/pip install torch==2.13.0 benchmarl==1.5.2 pettingzoo==1.27.0 \
        "gymnasium>=1.0,<2" pytest pytest-xdist
    /tmp/benchmarl-venv/bin/pip install --no-deps -e .           # marl_atc, no torchrl 0.15

    /tmp/benchmarl-venv/bin/python train/benchmarl_mappo.py --iterations 20     # training traffic
    /tmp/benchmarl-venv/bin/python train/benchmarl_mappo.py --scenario off_goal.yaml --n-slots 2 \
        --step-limit 24 --iterations 20 --frames-per-batch 48 --minibatch-size 12 --num-epochs 8 \
        --lmbda 0.8 --entropy-coef 0 --lr 3e-3 --gamma 0.9        # the slow test: about 20 s

(Not BenchMARL's ``[pettingzoo]`` extra: it asks for ``pettingzoo[all]``.)  The route is
BenchMARL's own: :func:`task_class` is a ``TaskClass`` (BenchMARL's PettingZoo one with its env
function replaced) whose env is TorchRL's ``PettingZooWrapper`` round
``marl_atc.parallel_env(..., fixed_agents=True)``: one group ``slot`` of ``n_slots`` agents, with
the view's action masks (the wrapper reads ``infos[slot]["action_mask"]`` and BenchMARL samples
and trains with them).  ``MappoConfig`` / ``IppoConfig`` (``--algorithm``), ``MlpConfig``
and ``ExperimentConfig`` start from BenchMARL's yaml defaults; the flags below replace the
sizes, rates and seeds, and BenchMARL's loggers, its own evaluation and its checkpoints are off.
``share_policy_params`` (BenchMARL's default) gives every slot the same actor; MAPPO's critic
sees all slots' observations.

What this route leaves out (the env card's "Fixed-agent view"): no per-aircraft ends (an
aircraft's exit or crash is not a ``terminated`` of its slot) and no loss mask (empty slots'
steps are trained on too; their reward is 0, their only action no-op).

Each iteration prints one line, from a BenchMARL ``Callback``: the PPO objective, critic and
entropy losses (means over the minibatches), BenchMARL's mean episode return of the episodes that
ended in the batch (per slot; nan where none ended), the mean reward per aircraft-step of the
batch, the greedy policy's return on the fixed evaluation episode (``--eval-seed``; line 0:
before training; only every ``--eval-every`` iterations and at the last one, nan between) and
the frames so far.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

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

#: TorchRL's ``PettingZooWrapper`` group of the slots ``slot_0 ... slot_{N-1}``.
GROUP = "slot"
#: BenchMARL's training-step entries printed per iteration, under shorter names.
LOSS_TERMS = {"loss_objective": "policy_loss", "loss_critic": "value_loss",
              "loss_entropy": "entropy_loss"}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--iterations", type=positive_int, default=10,
                   help="collect-then-update rounds (BenchMARL's max_n_iters)")
    p.add_argument("--algorithm", choices=["mappo", "ippo"], default="mappo",
                   help="BenchMARL's MAPPO (centralised critic) or IPPO")
    add_env_arguments(p, fixed_agents=True, step_limit=200)
    p.add_argument("--frames-per-batch", type=positive_int, default=256,
                   help="env steps per update (on_policy_collected_frames_per_batch)")
    p.add_argument("--minibatch-size", type=positive_int, default=64,
                   help="env steps per minibatch (on_policy_minibatch_size)")
    p.add_argument("--num-epochs", type=positive_int, default=4,
                   help="passes over a batch (on_policy_n_minibatch_iters)")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--entropy-coef", type=float, default=0.01)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--lmbda", type=float, default=0.95, help="GAE lambda")
    p.add_argument("--hidden", type=positive_int, default=64, help="MLP width (2 layers)")
    p.add_argument("--eval-every", type=int, default=0,
                   help="fly the fixed evaluation episode every this many iterations (and after "
                        "the last)")
    p.add_argument("--out", type=Path, default=None,
                   help="BenchMARL's experiment folder (default: a temporary one, removed)")
    add_run_arguments(p, seed_help="BenchMARL's experiment seed (env, torch, numpy)")
    args = fill_run_defaults(p.parse_args(argv))
    if args.eval_every < 0:
        p.error(f"--eval-every must be 0 or more, got {args.eval_every}")
    if args.minibatch_size > args.frames_per_batch:
        p.error(f"--minibatch-size ({args.minibatch_size}) exceeds --frames-per-batch "
                f"({args.frames_per_batch})")
    return args


def task_class(kwargs: dict):
    """A BenchMARL ``TaskClass`` of ``marl_atc.parallel_env(**kwargs)`` (the fixed-agent view):
    BenchMARL's PettingZoo task class with its env function, action spaces, state and step
    limit replaced.  The class is made here, so that ``--help`` needs no BenchMARL, and bound as
    this module's ``AirspaceTask``: BenchMARL pickles the task into its experiment folder."""
    global AirspaceTask
    from benchmarl.environments.pettingzoo.common import PettingZooClass

    import marl_atc

    class AirspaceTask(PettingZooClass):
        def get_env_fun(self, num_envs, continuous_actions, seed, device):
            def make():
                from torchrl.envs import PettingZooWrapper

                return PettingZooWrapper(env=marl_atc.parallel_env(**self.config), seed=seed,
                                         device=device)

            return make

        def supports_continuous_actions(self) -> bool:
            return False

        def supports_discrete_actions(self) -> bool:
            return True

        def has_state(self) -> bool:
            return False

        def has_render(self, env) -> bool:
            return False

        def max_steps(self, env) -> int:
            return self.step_limit

        @staticmethod
        def env_name() -> str:
            return "marl_atc"

    AirspaceTask.__qualname__ = "AirspaceTask"
    task = AirspaceTask(name="AIRSPACE", config=dict(kwargs))
    task.step_limit = marl_atc.parallel_env(**kwargs).config.step_limit
    return task


def greedy_act(experiment):
    """``act(obs, mask)`` for :func:`greedy_return`: BenchMARL's policy in its deterministic mode
    (the most likely allowed action per slot)."""
    import torch
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    def act(obs: np.ndarray, mask: np.ndarray) -> np.ndarray:
        td = TensorDict({GROUP: TensorDict({
            "observation": torch.as_tensor(obs, dtype=torch.float32),
            "action_mask": torch.as_tensor(mask)}, batch_size=obs.shape[:-1])}, batch_size=[])
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            return experiment.policy(td)[GROUP, "action"].numpy()

    return act


def build(args: argparse.Namespace, folder: Path, rows: list):
    """The BenchMARL experiment for ``args``, saving into ``folder`` (nothing but its config:
    loggers, json and checkpoints are off), appending the printed row of each iteration to
    ``rows``."""
    from benchmarl.algorithms import IppoConfig, MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    import marl_atc

    kwargs = env_kwargs(args)
    algorithm = (MappoConfig if args.algorithm == "mappo" else IppoConfig).get_from_yaml()
    algorithm.entropy_coef, algorithm.lmbda = args.entropy_coef, args.lmbda
    model = MlpConfig.get_from_yaml()
    model.num_cells = [args.hidden, args.hidden]
    config = ExperimentConfig.get_from_yaml()
    for key, value in dict(
            max_n_iters=args.iterations, max_n_frames=None, gamma=args.gamma, lr=args.lr,
            on_policy_collected_frames_per_batch=args.frames_per_batch,
            on_policy_n_envs_per_worker=1, on_policy_minibatch_size=args.minibatch_size,
            on_policy_n_minibatch_iters=args.num_epochs, evaluation=False, render=False,
            loggers=[], create_json=False, checkpoint_interval=0, checkpoint_at_end=False,
            save_folder=str(folder)).items():
        setattr(config, key, value)
    eval_env = marl_atc.parallel_env(**kwargs)
    experiment = Experiment(task=task_class(kwargs), algorithm_config=algorithm,
                            model_config=model, critic_model_config=model, seed=args.seed,
                            config=config, callbacks=[printer(args, eval_env, rows)])
    return experiment, eval_env


def printer(args: argparse.Namespace, eval_env, rows: list):
    """A BenchMARL ``Callback`` printing one line per iteration (the module docstring) and
    appending it to ``rows``; the fixed evaluation episode is flown on ``eval_env`` when due.
    Bound as this module's ``PrintIterations`` (BenchMARL pickles its callbacks too; this one
    pickles to nothing, there is nothing in it to restore)."""
    global PrintIterations
    from benchmarl.experiment.callback import Callback

    from marl_atc.env.fixed_agents import ACTIVE_INDEX

    class PrintIterations(Callback):
        def __getstate__(self):
            return {}

        def on_setup(self):
            self.t0 = time.perf_counter()

        def on_batch_collected(self, batch):
            active = batch[GROUP, "observation"][..., ACTIVE_INDEX] > 0
            rewards = batch["next", GROUP, "reward"][..., 0]
            self.reward = float(rewards[active].mean()) if bool(active.any()) else math.nan

        def on_train_end(self, training_td, group):
            exp = self.experiment
            it = exp.n_iters_performed + 1
            row = {short: float(training_td[key].mean()) for key, short in LOSS_TERMS.items()}
            due = it == args.iterations or bool(args.eval_every and it % args.eval_every == 0)
            row.update(mean_return=float(exp.mean_return), reward_per_aircraft_step=self.reward,
                       eval_return=greedy_return(eval_env, greedy_act(exp), args.eval_seed)
                       if due else math.nan,
                       frames=float(exp.total_frames), iteration_s=time.perf_counter() - self.t0)
            rows.append(row)
            print(format_iteration(it, row), flush=True)
            self.t0 = time.perf_counter()

    PrintIterations.__qualname__ = "PrintIterations"
    return PrintIterations()


def train(args: argparse.Namespace) -> list[dict[str, float]]:
    """Run ``args.iterations`` rounds of BenchMARL's experiment; returns the printed rows."""
    rows: list[dict[str, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.out) if args.out is not None else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        experiment, eval_env = build(args, folder, rows)
        before = greedy_return(eval_env, greedy_act(experiment), args.eval_seed)
        print(f"iteration 0: eval_return={before:.4g}", flush=True)
        experiment.run()
    return rows


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    """Parse ``argv`` and train (BenchMARL's experiment seeds torch, numpy and ``random``)."""
    args = parse_args(argv)
    try:
        import benchmarl  # noqa: F401
        import torch
    except ImportError as err:
        raise SystemExit("needs BenchMARL, in its own venv (see this script's docstring and "
                         f"docs/separate_envs.md)  ({err})") from err
    torch.set_num_threads(args.num_threads)
    return train(args)


if __name__ == "__main__":
    main()
