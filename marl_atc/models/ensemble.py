"""Several trained actors flown as one policy: the product of their masked action distributions.

An ensemble of the training seeds of one recipe is still a pure learned controller (no rule and
no planner at run time); it costs one forward per member, batched into one stacked forward when
the members share an architecture (:class:`~marl_atc.models.stacked.StackedGraphNet`).

Why the mean of the logits: each member's logits ``l_k`` are unnormalised log-probabilities,
and the action mask applied after the net renormalises each member over the allowed actions by
a constant per member.  The mean ``(1/K) Σ_k l_k`` is therefore, over any mask, the log of the
normalised geometric mean of the members' masked distributions (a product of experts), and its
argmax does not depend on the logits of actions the mask forbids, which masked training never
shapes.  An arithmetic mean of probabilities would need the mask inside the net.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from marl_atc.models.stacked import StackedGraphNet, stackable

__all__ = ["EnsembleActor"]


class EnsembleActor(nn.Module):
    """``K`` actor nets of one input signature as one net whose logits are their mean.

    Args:
        members: the nets, each ``forward(obs [..., M, F], mask [..., M], adj_all, adj_c1,
            adj_c2 [..., M, M]) -> logits [..., M, A]`` with the same ``A``.

    Inference only when the members are stackable (the stacked copy of their weights is taken
    once, detached); otherwise each member runs in turn.
    """

    def __init__(self, members: Sequence[nn.Module]):
        super().__init__()
        if len(members) < 2:
            raise ValueError(f"an ensemble needs two or more members, got {len(members)}")
        self.members = nn.ModuleList(members)
        self.out_dim = getattr(members[0], "out_dim", None)
        self._stacked = StackedGraphNet(list(members)) if stackable(list(members)) else None

    def forward(self, obs: Tensor, mask: Tensor, adj_all: Tensor, adj_c1: Tensor,
                adj_c2: Tensor) -> Tensor:
        """Mean logits ``[..., M, A]`` of the members on the same inputs."""
        if self._stacked is not None and not torch.is_grad_enabled():
            # the stacked forward takes [G, S, M, ...]: every member sees the same S rows
            k, m, lead = len(self.members), mask.shape[-1], mask.shape[:-1]
            rows = [obs.reshape(-1, m, obs.shape[-1]), mask.reshape(-1, m),
                    *(a.reshape(-1, m, m) for a in (adj_all, adj_c1, adj_c2))]
            out = self._stacked(*(x.unsqueeze(0).expand(k, *x.shape) for x in rows)).mean(0)
            return out.reshape(*lead, m, out.shape[-1])
        return torch.stack([net(obs, mask, adj_all, adj_c1, adj_c2)
                            for net in self.members]).mean(0)
