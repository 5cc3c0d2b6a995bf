"""How much of the imitation gap is memory: students fitted with and without the teacher's
internal state, compared on held-out teacher states.

    python eval/oracle_gap.py [--teacher mvp] [--n-intruders 6] [--features cpa_goal]
        [--summary] [--hours 2] [--airspaces 8] [--epochs 6] [--seed 0] [--out oracle.csv]

The teacher flies Poisson 1x traffic (``--airspaces`` × ``--hours``, seeds ``10_000 + seed …``,
10 % random executed actions so that the data also covers off-teacher states); two GAT actors
of the same architecture are fitted on it by the DAgger phase's own loss
(``training.imitation.fit_actor``):

* *student*: the observation (``--n-intruders``, ``--features``, ``--summary``);
* *oracle*: the same plus the teacher's two internal flags per aircraft (MVP: "has a current
  conflict", "holds because a pair is still in resolution", ``EXPERT_FLAGS_KEY``).

Both are scored on fresh teacher-flown data (other seeds, no random actions): agreement with
the teacher on all steps, on its resolution steps, and on those split into holds and conflict
resolutions.  What the oracle gains over the student is the share of the gap that the flags
(memory, for MVP) explain; what the oracle still misses is the model's and the data's.  This is
an offline, supervised measurement (no closed-loop flight).
"""

import argparse
import sys

import numpy as np
import torch

from marl_atc.atomic_io import atomic_write_text
from marl_atc.baselines import make_policy
from marl_atc.evaluation.imitation_gap import Agreement, agreement_counts
from marl_atc.models import ModelConfig, build_net
from marl_atc.rl import AirspaceGraphEnv
from marl_atc.sim import ObsSpec, SimConfig
from marl_atc.training.imitation import (
    EXPERT_FLAGS_KEY,
    LABEL_KEY,
    NOMINAL_KEY,
    WEIGHT_KEY,
    collect_round,
    fit_actor,
)


def _data(teacher_name, spec, hours, airspaces, seed, eps):
    cfg = SimConfig()
    cfg.traffic.mode, cfg.traffic.density, cfg.traffic.duration_s = "poisson", 1.0, hours * 3600
    env = AirspaceGraphEnv(cfg, n_airspaces=airspaces, seed=seed, obs=spec)
    steps = int(round(cfg.traffic.duration_s / cfg.airspace.decision_dt_s))
    with torch.no_grad():
        d = collect_round(env, make_policy(teacher_name), None, steps, eps,
                          np.random.default_rng(seed))
    env.close()
    if EXPERT_FLAGS_KEY[1] not in d.keys():
        raise ValueError(f"teacher {teacher_name!r} exposes no internal flags (last_holding)")
    return d


def _with_flags(d, oracle):
    if not oracle:
        return d
    d = d.clone()
    d.set("observation", torch.cat([d["observation"], d[EXPERT_FLAGS_KEY[1]]], dim=-1))
    return d


def _agreement(net, d):
    with torch.no_grad():
        logits = net(d["observation"], d["mask"], d["adj_all"], d["adj_c1"], d["adj_c2"])
        logits = logits.masked_fill(~d["action_mask"], torch.finfo(logits.dtype).min)
    pred, label = logits.argmax(-1), d[LABEL_KEY[1]]
    counts = agreement_counts(pred == label, d[WEIGHT_KEY[1]], label, d[NOMINAL_KEY[1]],
                              d[EXPERT_FLAGS_KEY[1]][..., 0] > 0)
    a = Agreement.from_counts(counts)
    return {"all": a.all_steps, "resolution": a.resolution_steps, "hold": a.hold_steps,
            "conflict": a.conflict_steps, "resolution_share": a.resolution_share,
            "hold_share": a.hold_share}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--teacher", default="mvp")
    parser.add_argument("--n-intruders", type=int, default=6)
    parser.add_argument("--features", default="cpa_goal")
    parser.add_argument("--summary", action="store_true")
    parser.add_argument("--hours", type=float, default=2.0)
    parser.add_argument("--airspaces", type=int, default=8)
    parser.add_argument("--epochs", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    try:
        spec = ObsSpec(n_intruders=args.n_intruders, intruder_features=args.features,
                       summary=args.summary)
        train = _data(args.teacher, spec, args.hours, args.airspaces, 10_000 + 100 * args.seed,
                      0.1)
        test = _data(args.teacher, spec, 1.0, 4, 20_000 + 100 * args.seed, 0.0)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    rows = []
    for oracle in (False, True):
        gen = torch.Generator().manual_seed(args.seed)
        with torch.random.fork_rng():
            torch.manual_seed(int(torch.randint(0, 2**31, (1,), generator=gen)))
            net = build_net(spec.dim + (2 if oracle else 0), 7, ModelConfig())
            fit_actor(net, _with_flags(train, oracle), args.epochs, 64, 1e-3, 0.5)
        rows.append({"teacher": args.teacher, "student": "oracle" if oracle else "student",
                     **_agreement(net, _with_flags(test, oracle))})
    cols = list(rows[0])
    text = ",".join(cols) + "\n" + "\n".join(
        ",".join(f"{r[c]:.4f}" if isinstance(r[c], float) else str(r[c]) for c in cols)
        for r in rows) + "\n"
    print(text, end="")
    if args.out:
        atomic_write_text(args.out, text)


if __name__ == "__main__":
    main()
