"""Advantage estimation and one optimisation update (A2C or clipped PPO) on a ``[B, T]`` batch.

Everything here is per aircraft slot and masked by ``("aircraft", "mask")``: absent slots carry
zero advantage (GAE ``valid``), are left out of the advantage statistics, and are left out of
every loss mean (``loss_mask_key``).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.objectives import LossModule

from marl_atc.configs import TrainingConfig
from marl_atc.rl import keys as K
from marl_atc.training.builders import ADVANTAGE_KEY, Modules

__all__ = ["compute_advantage", "masked_normalize", "update"]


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


def compute_advantage(loss: LossModule, batch: TensorDictBase, training: TrainingConfig
                      ) -> TensorDictBase:
    """Run the loss's GAE in place (no grad) and normalise the advantage over present aircraft."""
    with torch.no_grad():
        loss.value_estimator(batch)
        if training.normalize_advantage:
            adv = batch.get(ADVANTAGE_KEY)
            batch.set(ADVANTAGE_KEY, masked_normalize(adv, batch.get(K.MASK_KEY)))
    return batch


def _step(loss: LossModule, optimizer: torch.optim.Optimizer, modules: Modules,
          data: TensorDictBase, max_grad_norm: float) -> dict[str, float]:
    out = loss(data)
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
        return _step(loss, optimizer, modules, batch, training.max_grad_norm)
    flat = batch.reshape(-1)
    n = flat.shape[0]
    sums: dict[str, float] = {}
    count = 0
    for _ in range(training.ppo_epochs):
        for idx in torch.randperm(n, device=flat.device).chunk(training.ppo_minibatches):
            for k, v in _step(loss, optimizer, modules, flat[idx],
                              training.max_grad_norm).items():
                sums[k] = sums.get(k, 0.0) + v
            count += 1
    return {k: v / count for k, v in sums.items()}
