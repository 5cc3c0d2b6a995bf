"""How often a learned policy takes the expert's action, in states the expert itself reaches.

    python eval/expert_agreement.py CHECKPOINT [--expert mvp] [--hours 1] [--airspaces 4]
        [--density 1.0] [--seed 123] [--fit-epochs 30 [--fit-airspaces 4,8,16]
        [--fresh-airspaces 8] [--save-fitted OUT.pt] [--prev-action]]

Flies ``--airspaces`` Poisson airspaces of ``--hours`` hours with the expert (the states are the
expert's), and reports, over present and controllable aircraft: the share of steps where the
policy's greedy action equals the expert's; the share of *resolution* steps (the expert's action
differs from the nominal controller's, i.e. the expert is resolving or holding for a conflict)
and the agreement on them; for a planner expert, its own choices (the steps where it overrode its
base rule) and the agreement on them; the policy's deviations from nominal where the expert flies
nominally; and the confusion matrix on resolution steps (rows: expert action, columns: policy).
Used in docs/variants.md to explain why imitation students solve fewer conflicts than MVP.

With ``--fit-epochs`` a copy of the policy is fine-tuned on the labels and scored again, on its
own states and on a fresh day; ``--fit-airspaces`` repeats the fine-tuning on the labels of the
first k airspaces only, for each k, which gives the agreement on the fresh day as a function of
the amount of expert data (a learning curve of the expert's rare choices).

``--prev-action`` is the memory probe (docs/variants.md round 15): the labels are collected with
the previous step's action in the observation (``ObsSpec.prev_action``), the actor gets 7 more
input columns (zero weights, so it starts as the same function), and every fine-tuning is run
twice on the same labels - once with those columns zeroed (no memory) and once with them - so
the two arms differ only in what the student remembers.  The planner's own choices are split
into *continuations* (the aircraft flew the same action at the previous step) and *onsets*.
For a planner expert it first checks that the expert's choice depends on the present state only:
at sampled steps, a fresh planner on a copy of the simulator (no history) must choose the same.
"""

import argparse
import copy
import dataclasses
import sys
from pathlib import Path

import numpy as np
import torch

from marl_atc.baselines import make_policy
from marl_atc.baselines.checkpoint import load_actor, obs_spec_from_config
from marl_atc.checkpoint import export_fitted_actor
from marl_atc.rl import AirspaceGraphEnv
from marl_atc.rl.keys import ACTION_KEY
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
    parser.add_argument("--fit-airspaces", default=None,
                        help="comma-separated k: fine-tune on the first k airspaces' labels, "
                             "for each k (default: all of them)")
    parser.add_argument("--fresh-airspaces", type=int, default=None,
                        help="airspaces of the fresh day (default: --airspaces)")
    parser.add_argument("--save-fitted", type=Path, default=None,
                        help="write the policy fine-tuned on the most labels as a checkpoint "
                             "(the source checkpoint with its actor replaced, its variant "
                             "renamed <variant>_fit<k>)")
    parser.add_argument("--prev-action", action="store_true",
                        help="the memory probe (module docstring): fit with and without the "
                             "previous action in the observation, on the same labels")
    args = parser.parse_args()
    if args.fit_epochs < 0:
        parser.error(f"--fit-epochs must be >= 0, got {args.fit_epochs}")
    try:
        subsets = ([args.airspaces] if args.fit_airspaces is None else
                   sorted({int(k) for k in args.fit_airspaces.split(",")}))
    except ValueError:
        parser.error(f"--fit-airspaces takes comma-separated integers, got {args.fit_airspaces!r}")
    if not all(1 <= k <= args.airspaces for k in subsets):
        parser.error(f"--fit-airspaces values must lie in 1..--airspaces ({args.airspaces}), "
                     f"got {subsets}")
    if (args.save_fitted or args.fit_airspaces or args.prev_action) and not args.fit_epochs:
        parser.error("--fit-airspaces, --save-fitted and --prev-action need --fit-epochs > 0")
    try:
        actor, conf = load_actor(args.checkpoint)
    except (FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    cfg = SimConfig()
    cfg.traffic.mode, cfg.traffic.density = "poisson", args.density
    cfg.traffic.duration_s = args.hours * 3600.0
    steps = int(round(cfg.traffic.duration_s / cfg.airspace.decision_dt_s))
    spec = obs_spec_from_config(conf)
    arms = {"": None}
    prev_cols = None            # the previous-action columns, with --prev-action
    if args.prev_action:
        if spec.prev_action:
            sys.exit("error: --prev-action needs a checkpoint trained without obs.prev_action")
        if args.save_fitted:
            sys.exit("error: --prev-action writes no checkpoint (--save-fitted)")
        old = spec.feature_names
        spec = dataclasses.replace(spec, prev_action=True)
        actor = widen_input(actor, old, spec.feature_names)
        prev_cols = [spec.feature_names.index(f"prev_action_{a}") for a in range(7)]
        arms = {"no memory (previous action zeroed)": prev_cols, "previous action": None}
        if args.expert == "planner":
            check_history(cfg, args.seed, steps)

    def collect(seed, n_airspaces=args.airspaces):
        env = AirspaceGraphEnv(cfg, n_airspaces=n_airspaces, seed=seed, obs=spec)
        with torch.no_grad():
            return collect_round(env, make_policy(args.expert), None, steps, 0.0,
                                 np.random.default_rng(seed))

    d = collect(args.seed)
    report(actor, d, f"{args.checkpoint}", args.expert, confusion=True)
    if not args.fit_epochs:
        return
    fresh = collect(args.seed + 1, args.fresh_airspaces or args.airspaces)
    report(actor, fresh, "the same policy on a fresh day (seed + 1)", args.expert)
    # Rows are step-major (row = step * B + airspace): the first k airspaces are a k/B share.
    airspace = torch.arange(d.shape[0]) % args.airspaces
    for k in subsets:
        for arm, zeroed in arms.items():
            fitted = copy.deepcopy(actor).train()
            part, test = zero_columns(d[airspace < k], zeroed), zero_columns(fresh, zeroed)
            fit_actor(fitted, part, args.fit_epochs, 64, 3e-4, 1.0,
                      override_weight=args.override_weight,
                      generator=torch.Generator().manual_seed(args.seed))
            fitted.eval()
            tag = (f"fine-tuned {args.fit_epochs} epochs on {k} of {args.airspaces} airspaces"
                   + (f", {arm}" if arm else ""))
            report(fitted, part, f"{tag}, on its training states", args.expert, prev=prev_cols)
            report(fitted, test, f"{tag}, on the fresh day", args.expert, prev=prev_cols)
    if args.save_fitted:
        export_fitted_actor(args.checkpoint, args.save_fitted, fitted.state_dict(), f"fit{k}",
                            f"{args.fit_epochs} epochs on {args.expert} labels, {k} airspaces "
                            f"x {args.hours} h at {args.density}x, seed {args.seed}")
        print(f"wrote {args.save_fitted}")


def widen_input(actor: torch.nn.Module, old: tuple[str, ...], new: tuple[str, ...]
                ) -> torch.nn.Module:
    """A copy of the ``GraphNet`` ``actor`` whose first layer reads the features ``new`` (a
    superset of ``old``): the added columns get zero weights, so it computes the same logits."""
    net = copy.deepcopy(actor)
    first = getattr(net, "embed", [None])[0]
    if not isinstance(first, torch.nn.Linear) or first.in_features != len(old):
        raise ValueError("--prev-action needs a single GraphNet actor (not an ensemble)")
    wide = torch.nn.Linear(len(new), first.out_features)
    with torch.no_grad():
        wide.weight.zero_()
        wide.weight[:, [new.index(f) for f in old]] = first.weight
        wide.bias.copy_(first.bias)
    net.embed[0] = wide
    net.obs_dim = len(new)
    return net


def zero_columns(d, cols):
    """``d`` with the observation columns ``cols`` set to 0 (``d`` itself when ``cols`` is
    None)."""
    if cols is None:
        return d
    d = d.clone()
    d["observation"][..., cols] = 0.0
    return d


def check_history(cfg: SimConfig, seed: int, steps: int, every: int = 10) -> None:
    """Fly the planner on a 2-airspace day and, every ``every`` steps and at every step where it
    overrides its base, let a fresh planner (no history) choose on a copy of the simulator;
    print how often the two choices agree."""
    env = AirspaceGraphEnv(cfg, n_airspaces=2, seed=seed)
    sim, planner = env.sim, make_policy("planner")
    planner.reset(sim, [0, 1])
    td = env.reset()
    same = total = own = sampled = 0
    for t in range(steps):
        acts = planner.act(sim)
        if t % every == 0 or planner.last_overridden.any():
            sampled += 1
            fresh = make_policy("planner")
            fresh.reset(sim, [0, 1])
            again = fresh.act(copy.deepcopy(sim))
            live = sim.present & sim.controllable
            same += int(((again == acts) & live).sum())
            total += int(live.sum())
            own += int((planner.last_overridden & live).sum())
        td.set(ACTION_KEY, torch.from_numpy(np.where(sim.controllable, acts, 0)))
        _, td = env.step_and_maybe_reset(td)
    print(f"history check: a fresh planner on a copy of the state chooses as the live one in "
          f"{same} of {total} aircraft-steps ({own} of them the planner's own choices), "
          f"{sampled} sampled steps")


def report(actor, d, title: str, expert: str, confusion: bool = False, prev=None) -> None:
    """Print the agreement of ``actor`` with the expert labels of the collection ``d``
    (``prev``: the previous-action columns of the observation, to split the planner's own
    choices into continuations and onsets)."""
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
        if prev is not None:
            onehot = d["observation"][..., prev]
            cont = own & (onehot.sum(-1) > 0) & (onehot.argmax(-1) == label)
            onset = own & ~cont
            print(f"    continuations (same action at the previous step): {int(cont.sum())}, "
                  f"agreement {share((pred == label) & cont, cont):.3f}")
            print(f"    onsets: {int(onset.sum())}, "
                  f"agreement {share((pred == label) & onset, onset):.3f}")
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
