"""How often a learned policy takes the expert's action, in states the expert itself reaches.

    python eval/expert_agreement.py CHECKPOINT [--expert mvp] [--hours 1] [--airspaces 4]
        [--density 1.0] [--seed 123]

Flies ``--airspaces`` Poisson airspaces of ``--hours`` hours with the expert (the states are the
expert's), and reports, over present and controllable aircraft: the share of steps where the
policy's greedy action equals the expert's; the share of *resolution* steps (the expert's action
differs from the nominal controller's, i.e. the expert is resolving or holding for a conflict)
and the agreement on them; for a planner expert, its own choices (the steps where it overrode its
base rule) and the agreement on them; the policy's deviations from nominal where the expert flies
nominally; and the confusion matrix on resolution steps (rows: expert action, columns: policy).
Used in docs/variants.md to explain why imitation students solve fewer conflicts than MVP.
"""

import argparse
import copy
import sys

import numpy as np
import torch

from marl_atc.baselines import make_policy
from marl_atc.baselines.checkpoint import load_actor, obs_spec_from_config
from marl_atc.rl import AirspaceGraphEnv
from marl_atc.sim import SimConfig
from marl_atc.training.imitation import (
    LABEL_KEY,
    NOMINAL_KEY,
    OVERRIDE_KEY,
    WEIGHT_KEY,
    collect_round,
    fit_actor,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--expert", default="mvp")
    parser.add_argument("--hours", type=float, default=1.0)
    parser.add_argument("--airspaces", type=int, default=4)
    parser.add_argument("--density", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=123)
    parser.add_argument("--fit-epochs", type=int, default=0,
                        help="then fine-tune a copy of the policy this many epochs on the "
                             "expert's labels and report the agreement again, on these states "
                             "(can it fit them?) and on a fresh day (seed + 1: does it carry?)")
    parser.add_argument("--override-weight", type=float, default=10.0,
                        help="loss weight of a planner's own choices in the fine-tuning")
    args = parser.parse_args()
    if args.fit_epochs < 0:
        parser.error(f"--fit-epochs must be >= 0, got {args.fit_epochs}")
    try:
        actor, conf = load_actor(args.checkpoint)
    except (FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    cfg = SimConfig()
    cfg.traffic.mode, cfg.traffic.density = "poisson", args.density
    cfg.traffic.duration_s = args.hours * 3600.0
    steps = int(round(cfg.traffic.duration_s / cfg.airspace.decision_dt_s))

    def collect(seed):
        env = AirspaceGraphEnv(cfg, n_airspaces=args.airspaces, seed=seed,
                               obs=obs_spec_from_config(conf))
        with torch.no_grad():
            return collect_round(env, make_policy(args.expert), None, steps, 0.0,
                                 np.random.default_rng(seed))

    d = collect(args.seed)
    report(actor, d, f"{args.checkpoint}", args.expert, confusion=True)
    if args.fit_epochs:
        fresh = collect(args.seed + 1)
        report(actor, fresh, "the same policy on a fresh day (seed + 1)", args.expert)
        fitted = copy.deepcopy(actor).train()
        fit_actor(fitted, d, args.fit_epochs, 64, 3e-4, 1.0, override_weight=args.override_weight,
                  generator=torch.Generator().manual_seed(args.seed))
        fitted.eval()
        report(fitted, d, f"fine-tuned {args.fit_epochs} epochs, on its training states",
               args.expert)
        report(fitted, fresh, "fine-tuned, on the fresh day", args.expert)


def report(actor, d, title: str, expert: str, confusion: bool = False) -> None:
    """Print the agreement of ``actor`` with the expert labels of the collection ``d``."""
    with torch.no_grad():
        logits = actor(d["observation"], d["mask"], d["adj_all"], d["adj_c1"], d["adj_c2"])
        logits = logits.masked_fill(~d["action_mask"], torch.finfo(logits.dtype).min)
    pred, label = logits.argmax(-1), d[LABEL_KEY[1]]
    weight, nominal = d[WEIGHT_KEY[1]], d[NOMINAL_KEY[1]]
    resolve = weight & (label != nominal)
    calm = weight & (label == nominal)

    def share(num, den):
        return float(num.sum()) / max(1, int(den.sum()))

    print(f"{title}: {int(weight.sum())} aircraft-steps flown by {expert}")
    print(f"  agreement, all steps:            {share((pred == label) & weight, weight):.3f}")
    print(f"  resolution steps:                {share(resolve, weight):.3f} of all")
    print(f"  agreement on resolution steps:   {share((pred == label) & resolve, resolve):.3f}")
    print(f"  deviations where expert nominal: {share((pred != nominal) & calm, calm):.3f}")
    if OVERRIDE_KEY[1] in d.keys():   # a planner: its own choices, where it overrode its base
        own = weight & d[OVERRIDE_KEY[1]]
        print(f"  planner's own choices:           {int(own.sum())} aircraft-steps "
              f"({share(own, weight):.4f} of all)")
        print(f"  agreement on them:               {share((pred == label) & own, own):.3f}")
    if not confusion:
        return
    cm = torch.zeros(7, 7, dtype=torch.long)
    for a in range(7):
        for b in range(7):
            cm[a, b] = int(((label == a) & (pred == b) & resolve).sum())
    print("  confusion on resolution steps (rows: expert 0-6, columns: policy 0-6):")
    for a in range(7):
        print("   ", " ".join(f"{int(v):6d}" for v in cm[a]))


if __name__ == "__main__":
    main()
