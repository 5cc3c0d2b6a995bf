"""Plot a third-party learner's held-out learning curve beside the baselines of the same days.

    python train/plot_third_party.py RUN_DIR/metrics.json --out results/third-party/sb3.png

Reads the ``evaluation`` block that ``train/sb3_ppo.py``, ``train/torchrl_mappo.py`` and
``train/skrl_ippo.py`` write with ``--eval-every N --out DIR``:
``curve`` (the greedy policy on the held-out days at iteration 0, every N iterations and at the
end) and ``methods`` (no action, random and MVP on those same days).  Three panels over the
iterations: % potential conflicts solved, losses of separation per hour, and the return per
day; each baseline is a horizontal line.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

#: (key in the evaluation rows, panel title).
PANELS = (("solved_pct", "% potential conflicts solved"), ("los_per_h", "LoS per hour"),
          ("return", "return per day"))
#: Baselines drawn as lines, when present: (method name, label, style).
BASELINES = (("noop", "no action", ":"), ("random", "random", "--"), ("nominal", "nominal", "-"),
             ("mvp", "MVP", "-."))


def load_curve(path: Path) -> tuple[list[dict], dict[str, dict], list[int], str]:
    """``(curve, methods, seeds, name)`` of a metrics.json (``name``: its ``learner``, else
    SB3's ``args.algo``); ``ValueError`` naming what is missing when it has no held-out
    curve."""
    try:
        metrics = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"cannot read {path}: {err}") from err
    evaluation = metrics.get("evaluation") or {}
    curve = evaluation.get("curve") or []
    if not curve:
        raise ValueError(f"{path} has no evaluation.curve (run with --eval-days > 0 and "
                         "--eval-every N)")
    name = metrics.get("learner") or metrics.get("args", {}).get("algo", "learner")
    return curve, evaluation.get("methods", {}), evaluation.get("seeds", []), str(name)


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("metrics", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--title", default=None)
    args = parser.parse_args(argv)
    try:
        curve, methods, seeds, algo = load_curve(args.metrics)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from marl_atc.atomic_io import atomic_write

    its = [p["iteration"] for p in curve]
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4.2 * len(PANELS), 3.4),
                             constrained_layout=True)
    for ax, (key, title) in zip(axes, PANELS, strict=True):
        ax.plot(its, [p.get(key, float("nan")) for p in curve], "o-", label=algo)
        for name, label, style in BASELINES:
            if name in methods and methods[name].get(key) is not None:
                ax.axhline(methods[name][key], ls=style, color="grey", label=label)
        ax.set_title(title)
        ax.set_xlabel("iteration")
    axes[0].legend(fontsize=8)
    days = f"{len(seeds)} held-out days (seeds {seeds[0]}-{seeds[-1]})" if seeds else ""
    fig.suptitle(args.title or f"{algo}: greedy policy on {days}", fontsize=10)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(args.out, lambda f: fig.savefig(f, format=args.out.suffix.lstrip(".") or "png",
                                                 dpi=110))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
