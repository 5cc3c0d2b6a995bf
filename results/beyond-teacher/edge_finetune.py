"""Fine-tune a student not to step into a C2 box from its edge (docs/variants.md round 15 §7).

    .venv/bin/python results/beyond-teacher/edge_finetune.py CHECKPOINT OUT.pt \
        [--airspaces 8] [--hours 1] [--densities 1,2] [--seed 5000] [--epochs 10] [--weight 1]

The student flies ``--airspaces`` Poisson airspaces of ``--hours`` hours at each density (seeds
from ``--seed``: neither validation nor test days).  On its own states it is then fitted to two
targets: its own greedy actions (cross-entropy, which keeps what it does), except where that
action is forbidden, and a constraint, ``-log(1 - p(forbidden actions))`` weighted ``--weight``,
on every aircraft with a forbidden action.  An action is forbidden when it would take the
aircraft from outside an intruder's C2 into it by one altitude step: a climb or descent of
``alt_step_m`` with an intruder horizontally inside R_C2 whose vertical gap is at least H_C2
now and below H_C2 after the step (on the 100 m grid, pairs exactly H_C2 apart).  The written
checkpoint is the source with its actor replaced (variant ``<variant>_edge``); at run time it
is the network alone.
"""

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from marl_atc.baselines import make_policy
from marl_atc.baselines.checkpoint import load_actor, obs_spec_from_config
from marl_atc.checkpoint import export_fitted_actor
from marl_atc.rl import AirspaceGraphEnv
from marl_atc.rl import keys as K
from marl_atc.sim import SimConfig
from marl_atc.training.builders import NET_IN_KEYS
from marl_atc.training.imitation import LABEL_KEY, WEIGHT_KEY, collect_round, concat_records

FORBIDDEN = "edge_forbidden"
CLIMB, DESCEND = 1, 2


def forbidden_actions(sim) -> np.ndarray:
    """``[B, M, 7]`` bool: the climb / descent that would put the aircraft inside a C2 box it
    is outside now (module docstring)."""
    air = sim.config.airspace
    out = np.zeros(sim.present.shape + (7,), bool)
    pair = sim.present[:, :, None] & sim.present[:, None, :]
    np.einsum("bii->bi", pair)[...] = False
    dx = sim.x_m[:, None, :] - sim.x_m[:, :, None]
    dy = sim.y_m[:, None, :] - sim.y_m[:, :, None]
    dz = sim.z_m[:, None, :] - sim.z_m[:, :, None]     # [b, i, j]: z_j - z_i
    near = pair & (dx * dx + dy * dy < air.c2_radius_m ** 2) & \
        (np.abs(dz) >= air.c2_half_height_m)
    for action, step in ((CLIMB, air.alt_step_m), (DESCEND, -air.alt_step_m)):
        into = near & (np.abs(dz - step) < air.c2_half_height_m)
        out[..., action] = into.any(axis=2) & sim.controllable
    return out


def edge_losses(actor, g):
    """``(loss, cross-entropy, constraint)`` of one minibatch ``g`` of collected records."""
    logits = actor(*(g.get(k[1]) for k in NET_IN_KEYS))
    logits = logits.masked_fill(~g.get(K.ACTION_MASK_KEY[1]), torch.finfo(logits.dtype).min)
    label, weight, forb = g.get(LABEL_KEY[1]), g.get(WEIGHT_KEY[1]), g.get(FORBIDDEN)
    keep = weight & ~forb.gather(-1, label.unsqueeze(-1)).squeeze(-1)
    ce = torch.nn.functional.cross_entropy(logits.flatten(0, -2), label.flatten(),
                                           reduction="none").view_as(label)
    ce = (ce * keep).sum() / keep.sum().clamp_min(1)
    risky = weight & forb.any(-1)
    p_forb = (logits.softmax(-1) * forb).sum(-1)
    con = -(torch.log1p(-p_forb.clamp(max=1 - 1e-6)) * risky).sum() / risky.sum().clamp_min(1)
    return ce, con, risky


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("out", type=Path)
    parser.add_argument("--airspaces", type=int, default=8)
    parser.add_argument("--hours", type=float, default=1.0)
    parser.add_argument("--densities", default="1,2")
    parser.add_argument("--seed", type=int, default=5000)
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--weight", type=float, default=1.0)
    args = parser.parse_args()
    try:
        actor, conf = load_actor(args.checkpoint)
        student = make_policy(args.checkpoint)
    except (FileNotFoundError, ValueError) as err:
        sys.exit(f"error: {err}")
    spec = obs_spec_from_config(conf)
    parts = []
    for k, density in enumerate(float(d) for d in args.densities.split(",")):
        cfg = SimConfig()
        cfg.traffic.mode, cfg.traffic.density = "poisson", density
        cfg.traffic.duration_s = args.hours * 3600.0
        steps = int(round(cfg.traffic.duration_s / cfg.airspace.decision_dt_s))
        env = AirspaceGraphEnv(cfg, n_airspaces=args.airspaces, seed=args.seed + k, obs=spec)
        with torch.no_grad():
            parts.append(collect_round(env, student, None, steps, 0.0,
                                       np.random.default_rng(args.seed + k),
                                       extra=lambda sim: {FORBIDDEN: forbidden_actions(sim)}))
    data = concat_records(parts)
    weight, forb = data.get(WEIGHT_KEY[1]), data.get(FORBIDDEN)
    own = forb.gather(-1, data.get(LABEL_KEY[1]).unsqueeze(-1)).squeeze(-1) & weight
    print(f"{int(weight.sum())} aircraft-steps; {int((forb.any(-1) & weight).sum())} with a "
          f"forbidden action; the student took one in {int(own.sum())}")
    opt = torch.optim.Adam(actor.parameters(), lr=1e-4)
    gen = torch.Generator().manual_seed(args.seed)
    actor.train()
    for epoch in range(args.epochs):
        tot = [0.0, 0.0]
        chunks = torch.randperm(data.shape[0], generator=gen).split(64)
        for idx in chunks:
            ce, con, _ = edge_losses(actor, data[idx])
            loss = ce + args.weight * con
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(actor.parameters(), 1.0)
            opt.step()
            tot[0] += float(ce.detach())
            tot[1] += float(con.detach())
        print(f"epoch {epoch + 1}: cross-entropy {tot[0] / len(chunks):.4f}, constraint "
              f"{tot[1] / len(chunks):.4f}", flush=True)
    actor.eval()
    with torch.no_grad():
        logits = actor(*(data.get(k[1]) for k in NET_IN_KEYS))
        logits = logits.masked_fill(~data.get(K.ACTION_MASK_KEY[1]),
                                    torch.finfo(logits.dtype).min)
        greedy = logits.argmax(-1)
    still = forb.gather(-1, greedy.unsqueeze(-1)).squeeze(-1) & weight
    same = (greedy == data.get(LABEL_KEY[1])) & weight
    print(f"after: greedy forbidden in {int(still.sum())}; agrees with the start's action in "
          f"{float(same.sum()) / float(weight.sum()):.4f} of aircraft-steps")
    export_fitted_actor(args.checkpoint, args.out, actor.state_dict(), "edge",
                        f"edge_finetune.py {args.epochs} epochs, weight {args.weight}, "
                        f"{args.airspaces} airspaces x {args.hours} h at {args.densities}x, "
                        f"seed {args.seed}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
