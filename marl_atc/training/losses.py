"""Advantage estimation and one optimisation update (A2C or clipped PPO) on a ``[B, T]`` batch.

Everything here is per aircraft slot and masked by ``("aircraft", "mask")``: absent slots carry
zero advantage (GAE ``valid``), are left out of the advantage statistics, and are left out of
every loss mean (``loss_mask_key``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor
from torchrl.objectives import LossModule

from marl_atc.rl import keys as K
from marl_atc.training.builders import ADVANTAGE_KEY, NET_IN_KEYS, VALUE_KEY, Modules
from marl_atc.training.config import TrainingConfig

__all__ = ["ANCHOR_LOGITS_KEY", "anchor_kl", "compute_advantage", "fill_values",
           "masked_normalize", "update"]

#: Logits of the frozen anchor policy (``training.anchor_kl_coef``), per aircraft slot.
ANCHOR_LOGITS_KEY = (K.GROUP, "anchor_logits")


def masked_normalize(x: Tensor, mask: Tensor, eps: float = 1e-8) -> Tensor:
    """Standardise ``x`` over the entries where ``mask`` is True; other entries become 0.

    ``mask`` may lack ``x``'s trailing singleton dims (``[B, T, M]`` vs ``[B, T, M, 1]``).
    With fewer than two valid entries only the mean is removed (no std to divide by).
    """
    while mask.ndim < x.ndim:
        mask = mask.unsqueeze(-1)
    mask = mask.expand_as(x)
    n = mask.sum()
    if n == 0:
        return torch.zeros_like(x)
    zero = torch.zeros((), dtype=x.dtype, device=x.device)
    mean = torch.where(mask, x, zero).sum() / n
    centred = torch.where(mask, x - mean, zero)
    if n < 2:
        return centred
    std = (centred.pow(2).sum() / (n - 1)).sqrt()
    return centred / (std + eps)


def fill_values(critic: TensorDictModuleBase, batch: TensorDictBase) -> TensorDictBase:
    """Write ``V(s_t)`` and ``V(s_{t+1})`` of a ``[B, T]`` batch with one critic pass.

    Within a collected batch the next state of step ``t`` is the root state of step ``t + 1``
    (the collector copies it over), except where airspace ``b`` ended at ``t`` (it was reset
    in between) and at the last step.  So the critic runs once on the ``B·T`` root states plus
    those few next states, instead of on all ``2·B·T`` root and next states as TorchRL's GAE
    does.  The values are the same; the work is about halved.
    """
    b, t = batch.shape
    need_next = batch.get(("next", "done")).reshape(b, t).clone()
    need_next[:, -1] = True
    keys = critic.in_keys
    # Two calls rather than one on the concatenated states: concatenating would copy every
    # [M, M] adjacency of the batch once more (the critic is per sample, so this is the same).
    v_root = critic(batch.select(*keys)).get(VALUE_KEY)
    v_next = torch.empty_like(v_root)
    v_next[:, :-1] = v_root[:, 1:]
    v_next[need_next] = critic(batch.get("next").select(*keys)[need_next]).get(VALUE_KEY)
    batch.set(VALUE_KEY, v_root)
    batch.set(("next", VALUE_KEY), v_next)
    return batch


def compute_advantage(loss: LossModule, batch: TensorDictBase, training: TrainingConfig,
                      anchor: torch.nn.Module | None = None) -> TensorDictBase:
    """Run the loss's GAE in place (no grad) and normalise the advantage over present aircraft.

    With ``training.value_pass = "shared"`` the values come from :func:`fill_values` first.
    ``anchor`` (a frozen actor net, ``training.anchor_kl_coef > 0``): its logits are stored
    for :func:`anchor_kl`.
    """
    with torch.no_grad():
        if training.value_pass == "shared":
            fill_values(loss.critic_network, batch)
        loss.value_estimator(batch)
        if anchor is not None:
            batch.set(ANCHOR_LOGITS_KEY, anchor(*(batch.get(k) for k in NET_IN_KEYS)))
        if training.normalize_advantage:
            adv = batch.get(ADVANTAGE_KEY)
            batch.set(ADVANTAGE_KEY, masked_normalize(adv, batch.get(K.MASK_KEY)))
    return batch


def anchor_kl(actor_net: torch.nn.Module, data: TensorDictBase,
              logits: Tensor | None = None) -> Tensor:
    """Mean over present aircraft of KL(π_anchor ‖ π_θ) over the valid actions.

    ``data`` holds the frozen anchor's logits under :data:`ANCHOR_LOGITS_KEY` (written by
    :func:`compute_advantage`); π_θ is ``actor_net`` on the same states, with gradient, or
    ``logits`` ``[..., M, 7]`` when given (the actor's output on ``data``, e.g. from the loss's
    own actor pass).
    """
    if logits is None:
        logits = actor_net(*(data.get(k) for k in NET_IN_KEYS))
    mask = data.get(K.MASK_KEY)
    # On the present aircraft's rows [N, 7] only: most slots of Poisson traffic are empty, and
    # a softmax over 7 actions costs about as much per row as the network's output layer.
    valid = data.get(K.ACTION_MASK_KEY)[mask]
    log_p = torch.log_softmax(logits[mask].masked_fill(~valid, float("-inf")), dim=-1)
    log_q = torch.log_softmax(data.get(ANCHOR_LOGITS_KEY)[mask].masked_fill(~valid,
                                                                            float("-inf")), dim=-1)
    zero = torch.zeros((), dtype=log_p.dtype)
    kl = torch.where(valid, log_q.exp() * (log_q - log_p), zero).sum(dim=-1)   # [N]
    return kl.sum() / max(1, kl.numel())


@contextlib.contextmanager
def _outputs_of(net: torch.nn.Module) -> Iterator[list[Tensor]]:
    """Collect the outputs of every ``net`` forward inside the block (a forward hook)."""
    outputs: list[Tensor] = []
    handle = net.register_forward_hook(lambda _net, _args, out: outputs.append(out))
    try:
        yield outputs
    finally:
        handle.remove()


def _step(loss: LossModule, optimizer: torch.optim.Optimizer, modules: Modules,
          data: TensorDictBase, max_grad_norm: float, anchor_coef: float = 0.0
          ) -> dict[str, float]:
    if anchor_coef > 0:
        # TorchRL's loss runs the actor once on ``data``'s states; the anchor KL reuses those
        # logits (the same numbers as a second pass, and one actor forward and backward fewer).
        with _outputs_of(modules.actor_net) as logits:
            out = dict(loss(data))
        out["loss_anchor"] = anchor_coef * anchor_kl(
            modules.actor_net, data, logits[0] if len(logits) == 1 else None)
    else:
        out = dict(loss(data))
    total = sum(v for k, v in out.items() if k.startswith("loss_"))
    optimizer.zero_grad(set_to_none=True)
    total.backward()
    # Separate norms (TrainingConfig.max_grad_norm): the critic's large crash-value errors must
    # not shrink the actor's step.
    gn_actor = torch.nn.utils.clip_grad_norm_(modules.actor_net.parameters(), max_grad_norm)
    gn_critic = torch.nn.utils.clip_grad_norm_(modules.critic_net.parameters(), max_grad_norm)
    optimizer.step()
    stats = {k: float(v.detach()) for k, v in out.items() if v.numel() == 1}
    stats["loss_total"] = float(total.detach())
    stats["grad_norm_actor"] = float(gn_actor)
    stats["grad_norm_critic"] = float(gn_critic)
    if "loss_entropy" in out and loss.entropy_coeff > 0:
        # TorchRL's "entropy" entry averages over absent slots too; this one is masked.
        stats["entropy"] = float(-out["loss_entropy"].detach() / loss.entropy_coeff)
    return stats


def update(loss: LossModule, optimizer: torch.optim.Optimizer, modules: Modules,
           batch: TensorDictBase, training: TrainingConfig) -> dict[str, float]:
    """One update on a batch with advantages already computed; returns mean scalar stats.

    A2C: one gradient step on the whole batch.  PPO: ``ppo_epochs`` passes over
    ``ppo_minibatches`` random minibatches of airspace-steps (each keeps all its slots, so the
    graph of every sample stays whole).
    """
    if training.algorithm == "a2c":
        return _step(loss, optimizer, modules, batch, training.max_grad_norm,
                     training.anchor_kl_coef)
    # The loss reads the root states and the stored advantages and targets only: leaving the
    # next states out halves what every minibatch copies (adjacencies are [M, M] per sample).
    flat = batch.exclude("next").reshape(-1)
    n = flat.shape[0]
    sums: dict[str, float] = {}
    count = 0
    for _ in range(training.ppo_epochs):
        for idx in torch.randperm(n, device=flat.device).chunk(training.ppo_minibatches):
            for k, v in _step(loss, optimizer, modules, flat[idx], training.max_grad_norm,
                              training.anchor_kl_coef).items():
                sums[k] = sums.get(k, 0.0) + v
            count += 1
    return {k: v / count for k, v in sums.items()}
