"""Plot a training run's learning curve from its TorchRL CSV log.

    python train/plot_learning_curve.py RUN_DIR [--out docs/learning_curve.png]
        [--noop-return X] [--random-return Y] [--nominal-return Z] [--title T]

Panels, per update: mean episode return per aircraft, crashed aircraft per episode (the no-action
policy crashes all 30 of a training episode), and the loss terms.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main() -> None:
    """Command-line entry point."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--out", type=Path, default=Path("docs/learning_curve.png"))
    parser.add_argument("--exp-name", default="train")
    parser.add_argument("--title", default=None)
    parser.add_argument("--noop-crashes", type=float, default=30.0,
                        help="crashed aircraft per episode under the no-action policy")
    parser.add_argument("--noop-return", type=float, default=None,
                        help="mean return per aircraft under the no-action policy")
    parser.add_argument("--random-return", type=float, default=None,
                        help="mean return per aircraft under the uniform random policy")
    parser.add_argument("--nominal-return", type=float, default=None,
                        help="mean return per aircraft under the greedy nominal controller")
    args = parser.parse_args()

    from marl_atc.training.loggers import read_csv_scalar

    def get(name):
        rows = read_csv_scalar(args.run_dir, args.exp_name, name)
        return [s for s, _ in rows], [v for _, v in rows]

    steps_ep, episodes = get("episodes")
    x_of = dict(zip(steps_ep, episodes, strict=True))

    def by_episode(name):
        steps, values = get(name)
        return [x_of.get(s, float("nan")) for s in steps], values

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    ax = axes[0]
    ax.plot(*by_episode("episode_return_per_aircraft"), label="policy")
    if args.noop_return is not None:
        ax.axhline(args.noop_return, color="r", ls="--", label="no action")
    if args.random_return is not None:
        ax.axhline(args.random_return, color="gray", ls=":", label="uniform random")
    if args.nominal_return is not None:
        ax.axhline(args.nominal_return, color="g", ls="-.", label="nominal (greedy, no avoidance)")
    ax.set(xlabel="training episodes", ylabel="mean episode return per aircraft",
           title="return")
    ax.legend()
    ax = axes[1]
    ax.plot(*by_episode("crashed_aircraft_per_episode"), label="policy")
    ax.axhline(args.noop_crashes, color="r", ls="--", label="no action")
    ax.set(xlabel="training episodes", ylabel="crashed aircraft per episode", title="crashes")
    ax.legend()
    ax = axes[2]
    for name in ("loss_objective", "loss_critic", "entropy"):
        ax.plot(*get(name), label=name)
    ax.set(xlabel="update", title="losses / entropy", yscale="symlog")
    ax.legend()
    if args.title:
        fig.suptitle(args.title)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
