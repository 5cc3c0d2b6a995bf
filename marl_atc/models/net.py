"""The Fig. 4 actor / critic network (paper §V.A, docs/model.md §6).

Per aircraft slot::

    e = ReLU(Linear(ReLU(Linear(obs))))                  # obs [..., M, F] -> e [..., M, 128]
    g_k = GraphLayer_k(e, A_k), k in {all, C1, C2}       # three layers, separate weights
    h = ReLU(e + g_all + g_C1 + g_C2)                    # skip connection + sum
    out = Linear(ReLU(Linear(h)))                        # [..., M, out_dim]

Actor and critic share this architecture, not the weights: ``out_dim`` is 7 logits for the actor
(the softmax lives in the distribution) and 1 value for the critic.  Absent slots are masked out
everywhere: their observations are replaced by 0 before the first layer (so NaN/inf padding cannot
leak, not even into gradients), the graph layers ignore them as senders, and their outputs are
exactly 0 (finite logits).  Leading batch dims are free, and the net runs under ``torch.vmap``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn
from torch._C._functorch import is_batchedtensor

from marl_atc.models.compact import compacted
from marl_atc.models.config import ModelConfig
from marl_atc.models.layers import _as_bool, build_graph_layer, parallel_graph_layers
from marl_atc.sim.dynamics import N_ACTIONS

# N_ACTIONS is the simulator's (marl_atc.sim.dynamics), re-exported: the actor's output width.
__all__ = ["N_ACTIONS", "GraphNet", "make_actor_net", "make_critic_net", "per_slot_forward"]


class GraphNet(nn.Module):
    """Embedding MLP -> three parallel graph layers (A_all, A_C1, A_C2) -> output head.

    Args:
        obs_dim: per-aircraft observation width ``F``.
        out_dim: per-aircraft output width (7 actor logits, 1 critic value).
        layer: graph layer name, ``"gat"`` or ``"gcn"`` (see ``GRAPH_LAYERS``).
        hidden_dims: embedding MLP widths; the last is the graph-layer width (default 64, 128).
        head_dim: hidden width of the output head (default 64).
        gat_heads: GAT heads, concatenated; must divide ``hidden_dims[-1]``.
        gat_negative_slope: LeakyReLU slope of the GAT attention logits.
        compact: run the layers on the present aircraft only (see
            :func:`marl_atc.models.compact.compacted`); the outputs are the same up to float
            rounding.  Skipped under ``torch.vmap``, where shapes cannot depend on data.

    Raises:
        ValueError: unknown ``layer`` or invalid sizes (see ``ModelConfig.validate``).
    """

    def __init__(self, obs_dim: int, out_dim: int, layer: str = "gat",
                 hidden_dims: Sequence[int] = (64, 128), head_dim: int = 64,
                 gat_heads: int = 4, gat_negative_slope: float = 0.2,
                 compact: bool = True) -> None:
        super().__init__()
        self.compact = compact
        cfg = ModelConfig(layer=layer, hidden_dims=list(hidden_dims), head_hidden_dim=head_dim,
                          gat_heads=gat_heads, gat_negative_slope=gat_negative_slope)
        cfg.validate()
        for name, value in (("obs_dim", obs_dim), ("out_dim", out_dim)):
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        self.obs_dim = obs_dim
        self.out_dim = out_dim
        self.layer = layer

        embed: list[nn.Module] = []
        width = obs_dim
        for d in cfg.hidden_dims:
            embed += [nn.Linear(width, d), nn.ReLU()]
            width = d
        self.embed = nn.Sequential(*embed)
        # Order matches forward's (adj_all, adj_c1, adj_c2).
        self.graph_layers = nn.ModuleList(
            build_graph_layer(layer, width, width, gat_heads=gat_heads,
                              gat_negative_slope=gat_negative_slope)
            for _ in range(3)
        )
        self.head = nn.Sequential(nn.Linear(width, head_dim), nn.ReLU(),
                                  nn.Linear(head_dim, out_dim))

    @classmethod
    def from_config(cls, obs_dim: int, out_dim: int, cfg: ModelConfig) -> GraphNet:
        """Build from a ``ModelConfig``."""
        return cls(obs_dim, out_dim, **cfg.net_kwargs())

    def forward(self, observation: Tensor, mask: Tensor, adj_all: Tensor, adj_c1: Tensor,
                adj_c2: Tensor) -> Tensor:
        """Per-aircraft outputs.

        Args:
            observation: ``[..., M, F]`` float.
            mask: ``[..., M]`` bool, slot holds a present aircraft.
            adj_all, adj_c1, adj_c2: ``[..., M, M]`` bool adjacency, no self-loops needed.

        Returns:
            ``[..., M, out_dim]``; rows of absent slots are exactly 0.
        """
        return per_slot_forward(self, observation, mask, (adj_all, adj_c1, adj_c2))

    def _dense_forward(self, observation: Tensor, mask: Tensor, adjs: tuple[Tensor, ...]
                       ) -> Tensor:
        keep = mask.unsqueeze(-1)
        # where (not multiply) so NaN/inf in padding neither propagates nor poisons gradients.
        x = torch.where(keep, observation, torch.zeros((), dtype=observation.dtype,
                                                      device=observation.device))
        e = self.embed(x)
        h = e + parallel_graph_layers(self.graph_layers, e, adjs, mask)
        out = self.head(torch.relu(h))
        return out.masked_fill(~keep, 0.0)


def per_slot_forward(net: nn.Module, observation: Tensor, mask: Tensor,
                     adjs: tuple[Tensor, ...]) -> Tensor:
    """Check a graph net's inputs and run its ``_dense_forward(observation, mask, adjs)``, on
    the present aircraft only when ``net.compact`` (not under ``torch.vmap``, where shapes
    cannot depend on data).  Shared by every net with the ``GraphNet`` interface.

    Raises:
        ValueError: an observation width other than ``net.obs_dim``, or shapes that disagree.
    """
    m = observation.shape[-2]
    if observation.shape[-1] != net.obs_dim:
        raise ValueError(f"observation last dim {observation.shape[-1]} != obs_dim "
                         f"{net.obs_dim}")
    if mask.shape != observation.shape[:-1]:
        raise ValueError(f"mask shape {tuple(mask.shape)} does not match observation "
                         f"{tuple(observation.shape)}")
    for name, adj in zip(("adj_all", "adj_c1", "adj_c2"), adjs, strict=True):
        if adj.shape != (*mask.shape, m):
            raise ValueError(f"{name} shape {tuple(adj.shape)} != {(*mask.shape, m)}")
    mask = _as_bool(mask)
    if net.compact and not is_batchedtensor(mask):
        return compacted(net._dense_forward, observation, mask, adjs, net.out_dim)
    return net._dense_forward(observation, mask, adjs)


def make_actor_net(obs_dim: int, layer: str = "gat", n_actions: int = N_ACTIONS,
                   **kw) -> GraphNet:
    """Actor network: ``[..., M, obs_dim]`` -> ``[..., M, n_actions]`` logits.

    ``kw`` goes to ``GraphNet`` (``hidden_dims``, ``head_dim``, ``gat_heads``, ...).
    """
    return GraphNet(obs_dim, n_actions, layer=layer, **kw)


def make_critic_net(obs_dim: int, layer: str = "gat", **kw) -> GraphNet:
    """Critic network: ``[..., M, obs_dim]`` -> ``[..., M, 1]`` per-aircraft values.

    ``kw`` goes to ``GraphNet`` (``hidden_dims``, ``head_dim``, ``gat_heads``, ...).
    """
    return GraphNet(obs_dim, 1, layer=layer, **kw)
