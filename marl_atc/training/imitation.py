"""Imitation warm start: DAgger from a rule-based expert (MVP by default) before RL.

A "beat it" variant (``training.imitation``).  The A2C policy of the paper learns goal-seeking
within minutes but barely learns to avoid cross traffic (results/paper-grid); the MVP resolver
already does.  This phase teaches the actor the expert's actions by supervised learning, so the
RL phase starts from a policy that avoids, and can then trade maneuvers and delay against
safety under the environment's own reward.

Procedure (Ross et al., 2011, DAgger), over ``rounds`` rounds:

1. Collect ``steps_per_round`` decision steps of ``B`` airspaces (``imitation.n_airspaces``,
   default ``training.n_airspaces``) of the run's training scenario or, with
   ``imitation.traffic="poisson"``, of evaluation-like Poisson traffic (:func:`imitation_env`).
   Round 0 flies the expert; later rounds fly the current student (argmax), so the data covers
   the states the student itself reaches. In every round a fraction ``explore_eps`` of the
   executed actions is replaced by uniform random ones. The *label* is always the expert's
   action in the visited state.
2. Fit the actor on all data so far: masked cross-entropy over present, controllable aircraft
   (an uncontrollable aircraft's only action carries no information), ``epochs`` passes of
   Adam over minibatches of ``minibatch_steps`` airspace-steps (each keeps its whole graph).

The critic is not trained here; ``training.critic_warmup_updates`` lets the RL phase fit it
before the actor moves.  Randomness: executed-action noise draws from
``SeedSequence([seed, IMITATION_STREAM])``; minibatch order and weights come from the run's
own torch stream (:mod:`marl_atc.training.rng`).
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from marl_atc.baselines.simple import sim_nominal_actions
from marl_atc.models.compact import SlotRows
from marl_atc.rl import keys as K
from marl_atc.sim import N_ACTIONS
from marl_atc.sim.compact import present_first_slots
from marl_atc.training.builders import NET_IN_KEYS, Modules

__all__ = ["IMITATION_STREAM", "collect_round", "fit_actor", "imitation_loss", "pretrain"]

#: Stream tag of the executed-action noise (kept apart from traffic and policy streams).
IMITATION_STREAM = 7_101

log = logging.getLogger(__name__)

_KEEP = [*NET_IN_KEYS, K.ACTION_MASK_KEY]
_ADJ = {k[1] for k in K.ADJ_KEYS}
LABEL_KEY = (K.GROUP, "expert_action")
WEIGHT_KEY = (K.GROUP, "imitation_weight")
#: The nominal controller's action in the same state: where the expert's label differs, the
#: expert is resolving a conflict (the rare samples that ``avoidance_weight`` up-weights).
NOMINAL_KEY = (K.GROUP, "nominal_action")
#: The expert's internal state in the same state, where it has one (the MVP family's
#: ``last_in_conflict`` / ``last_holding``): what an oracle student may also see
#: (``eval/oracle_gap.py``), and what splits resolution steps into conflicts and holds.
EXPERT_FLAGS_KEY = (K.GROUP, "expert_flags")
#: Where the expert is a planner (``baselines/planner.py``): the aircraft whose label is the
#: planner's own choice, not its base rule's (``last_overridden``): well under 1 % of the
#: samples, and the only ones that teach the student anything beyond the rule it already copies
#: (``override_weight`` up-weights them).
OVERRIDE_KEY = (K.GROUP, "expert_override")


def _expert(name: str):
    from marl_atc.baselines import make_policy

    policy = make_policy(name)
    if not hasattr(policy, "act"):
        raise ValueError(f"training.imitation.expert={name!r} is not a policy")
    return policy


def _compact(rec: TensorDict, present: np.ndarray) -> TensorDict:
    """``rec`` ``[B, M]`` with each airspace's present aircraft moved to the front (stable) and
    the slots cut to the largest present count ``P`` (≥ 1): ``[B, P]``.  The nets are
    permutation-equivariant and padding-invariant, and Poisson traffic leaves most of its 64+
    slots empty, so this cuts the fitting cost several-fold."""
    # The env's records live on its device (the run's device); the slot order is the core's.
    slots = torch.from_numpy(present_first_slots(present)).to(rec.device or "cpu")
    layout = SlotRows.of(slots, present.shape[1])
    out = {key: layout.gather_pairs(value) if key in _ADJ else layout.gather(value)
           for key, value in rec.items()}
    return TensorDict(out, batch_size=list(slots.shape))


def _pad_slots(rec: TensorDict, p: int) -> TensorDict:
    """``rec`` ``[n, P0]`` padded with empty slots to ``[n, p]`` (absent: all actions allowed,
    as the env marks empty slots)."""
    n, p0 = rec.shape
    if p0 == p:
        return rec
    out = {}
    for key, value in rec.items():
        pad = [0, 0] * (value.ndim - 2) + [0, p - p0]
        if key in _ADJ:
            pad = [0, p - p0, 0, p - p0]
        fill = True if key == K.ACTION_MASK_KEY[1] else 0
        out[key] = torch.nn.functional.pad(value, pad, value=fill) if value.dtype != torch.bool \
            else torch.nn.functional.pad(value.to(torch.uint8), pad, value=int(fill)).bool()
    return TensorDict(out, batch_size=[n, p])


def concat_records(records: list[TensorDict]) -> TensorDict:
    """Stack ``[n_i, P_i]`` records into ``[Σn_i, max P_i]`` (padding with empty slots)."""
    p = max(r.shape[1] for r in records)
    return torch.cat([_pad_slots(r, p) for r in records], dim=0)


def collect_round(env, expert, student, steps: int, explore_eps: float,
                  rng: np.random.Generator, progress: bool = False,
                  extra=None) -> TensorDict:
    """``steps`` decision steps of ``env`` (an ``AirspaceGraphEnv``); returns ``[steps·B, P]``
    with each step's present aircraft first (``_compact``; P = the largest count seen).

    Flies ``student`` (a policy on the core, or ``None`` for the expert itself), with a fraction
    ``explore_eps`` of actions replaced at random; stores the network inputs, the action mask,
    the expert's action as the label, the nominal controller's action, the expert's internal
    flags where it has them (:data:`EXPERT_FLAGS_KEY`), and a weight (1 where the aircraft is
    present and controllable).  ``extra`` (optional): ``fn(sim) -> {name: [B, M, ...] array}``
    called before each step, its arrays stored under their names (per-aircraft targets of a
    loss other than the labels, e.g. actions a constraint forbids).
    """
    from tqdm.auto import tqdm

    sim = env.sim
    expert.reset(sim, list(range(env.n_airspaces)))
    if student is not None:
        student.reset(sim, list(range(env.n_airspaces)))
    td = env.reset()
    out = []
    for _ in tqdm(range(steps), disable=not progress, desc="imitation: collect", leave=False):
        label = expert.act(sim)
        acts = label if student is None else student.act(sim)
        noise = rng.random(label.shape) < explore_eps
        acts = np.where(noise, rng.integers(0, N_ACTIONS, label.shape), acts)
        acts = np.where(sim.controllable, acts, 0)
        group = td.get(K.GROUP)
        rec = group.select(*(k[1] for k in _KEEP)).clone()
        rec.set(LABEL_KEY[1], torch.from_numpy(np.where(sim.controllable, label, 0)))
        rec.set(WEIGHT_KEY[1], torch.from_numpy(sim.present & sim.controllable))
        rec.set(NOMINAL_KEY[1], torch.from_numpy(sim_nominal_actions(sim)))
        if getattr(expert, "last_holding", None) is not None:
            flags = np.stack([expert.last_in_conflict, expert.last_holding], axis=-1)
            rec.set(EXPERT_FLAGS_KEY[1], torch.from_numpy(flags.astype(np.float32)))
        if getattr(expert, "last_overridden", None) is not None:
            rec.set(OVERRIDE_KEY[1], torch.from_numpy(expert.last_overridden & sim.controllable))
        for name, value in (extra(sim) if extra is not None else {}).items():
            rec.set(name, torch.from_numpy(np.ascontiguousarray(value)))
        out.append(_compact(rec, sim.present))
        td.set(K.ACTION_KEY, torch.from_numpy(acts.astype(np.int64)))
        _, td = env.step_and_maybe_reset(td)
    return concat_records(out)


def imitation_loss(actor_net: torch.nn.Module, g: TensorDict, avoidance_weight: float = 1.0,
                   override_weight: float = 1.0) -> tuple[torch.Tensor, float]:
    """Masked cross-entropy of ``actor_net``'s logits against the expert labels; returns
    ``(loss, accuracy)`` over weighted entries (``g``: ``[n, M]`` "aircraft"-group records of
    :func:`collect_round`).  Entries whose label differs from the nominal action count
    ``avoidance_weight`` times in the loss, and a planner's own choices (:data:`OVERRIDE_KEY`)
    ``override_weight`` times on top (accuracy stays unweighted)."""
    logits = actor_net(*(g.get(k[1]) for k in NET_IN_KEYS))
    logits = logits.masked_fill(~g.get(K.ACTION_MASK_KEY[1]), torch.finfo(logits.dtype).min)
    weight = g.get(WEIGHT_KEY[1])
    label = g.get(LABEL_KEY[1])
    ce = torch.nn.functional.cross_entropy(logits.flatten(0, -2), label.flatten(),
                                           reduction="none").view_as(label)
    n = weight.sum().clamp_min(1)
    w = weight.to(ce.dtype)
    if avoidance_weight != 1.0 and NOMINAL_KEY[1] in g.keys():
        w = w * torch.where(label != g.get(NOMINAL_KEY[1]), avoidance_weight, 1.0)
    if override_weight != 1.0 and OVERRIDE_KEY[1] in g.keys():
        w = w * torch.where(g.get(OVERRIDE_KEY[1]), override_weight, 1.0)
    loss = (ce * w).sum() / w.sum().clamp_min(1e-12)
    acc = float(((logits.argmax(-1) == label) & weight).sum() / n)
    return loss, acc


def fit_actor(actor_net: torch.nn.Module, data: TensorDict, epochs: int, minibatch_steps: int,
              lr: float, max_grad_norm: float, optimizer: torch.optim.Optimizer | None = None,
              progress: bool = False, avoidance_weight: float = 1.0,
              override_weight: float = 1.0, generator: torch.Generator | None = None
              ) -> tuple[torch.optim.Optimizer, dict[str, float]]:
    """``epochs`` passes of Adam over ``data`` (``[N, M]``); returns the optimiser (reused
    across rounds) and the last epoch's mean loss and accuracy.  ``generator`` draws the
    minibatch order (None: torch's default generator, which the trainer seeds)."""
    from tqdm.auto import tqdm

    opt = optimizer or torch.optim.Adam(actor_net.parameters(), lr=lr)
    n = data.shape[0]
    stats: dict[str, float] = {}
    for _ in tqdm(range(epochs), disable=not progress, desc="imitation: fit", leave=False):
        tot_loss = tot_acc = 0.0
        chunks = torch.randperm(n, generator=generator).split(minibatch_steps)
        for idx in chunks:
            loss, acc = imitation_loss(actor_net, data[idx], avoidance_weight, override_weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(actor_net.parameters(), max_grad_norm)
            opt.step()
            tot_loss += float(loss.detach())
            tot_acc += acc
        stats = {"imitation_loss": tot_loss / len(chunks),
                 "imitation_accuracy": tot_acc / len(chunks)}
    return opt, stats


def pretrain(im, obs, max_grad_norm: float, progress: bool, modules: Modules, env_maker,
             seed: int, logger=None) -> dict[str, Any]:
    """Run the DAgger phase ``im`` (``training.imitation``) on ``modules.actor_net`` in place,
    the student observing as ``obs`` (the run's ``ObsSpec``), its gradients clipped at
    ``max_grad_norm``, with progress bars when ``progress``; ``env_maker`` builds the data env
    (:func:`~marl_atc.training.builders.build_imitation_env`).

    Logs ``imitation_loss`` / ``imitation_accuracy`` / ``imitation_samples`` per round when a
    logger is given, at steps ``1 − rounds … 0`` (before RL update 1, so a resume's trimming of
    rows logged after the last checkpoint keeps them); returns the last round's stats.
    """
    from marl_atc.baselines import LearnedPolicy
    from marl_atc.training.loggers import log_scalars

    expert = _expert(im.expert)
    rng = np.random.default_rng(np.random.SeedSequence([seed, IMITATION_STREAM]))
    env = env_maker()
    data: TensorDict | None = None
    opt = None
    stats: dict[str, float] = {}
    net = modules.actor_net
    for r in range(im.rounds):
        student = None
        if r > 0:
            student = LearnedPolicy(net, obs, name="student")
        net.eval()
        with torch.no_grad():
            fresh = collect_round(env, expert, student, im.steps_per_round, im.explore_eps, rng,
                                  progress)
        data = fresh if data is None else concat_records([data, fresh])
        net.train()
        opt, stats = fit_actor(net, data, im.epochs, im.minibatch_steps, im.lr,
                               max_grad_norm, opt, progress, im.avoidance_weight,
                               im.override_weight)
        stats = {**stats, "imitation_samples": float(data.get(WEIGHT_KEY[1]).sum())}
        if logger is not None:
            log_scalars(logger, stats, r + 1 - im.rounds)
        log.info("imitation round %d/%d (%s): accuracy %.3f, loss %.3f on %d samples", r + 1,
                 im.rounds, "expert" if r == 0 else "student", stats["imitation_accuracy"],
                 stats["imitation_loss"], stats["imitation_samples"])
    env.close()
    return stats
