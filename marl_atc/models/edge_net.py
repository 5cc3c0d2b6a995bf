"""Edge-feature graph attention: a Fig. 4 net that sees every neighbour relative to itself.

The paper's GAT scores a neighbour ``j`` of ``i`` as ``LeakyReLU(a_dst . W x_i + a_src . W x_j)``:
a sum of a term of ``i`` and a term of ``j``, so the ranking of ``i``'s neighbours is the same
for every receiver (static attention), and the relative geometry of the pair - the quantity a
conflict depends on - has to be inferred from two absolute embeddings.  ``EdgeGraphNet``
(``model.layer=edge_gat``) instead computes the relative geometry of every ordered pair from the
observation and feeds it to a dynamic (GATv2-style) attention layer whose scores and messages
both see it.

**Edge features** (:func:`edge_features`, ``EDGE_FEATURES``), ``[..., M, M, E]`` with E = 10,
entry ``[..., i, j, :]`` = ``j`` relative to the receiver ``i`` (``j - i``), computed from the 9
own features that open every observation (``marl_atc.sim.observation.OWN_FEATURES``) after
un-normalising them with the constants of the ``AirspaceConfig`` the observation was made with
(default ``AirspaceConfig()``):

======== ================================================================ ===========
name     meaning                                                          range
======== ================================================================ ===========
dx, dy   east / north offset of j / R_C1                                  ±2R/R_C1
dz       vertical offset / H_C1                                           ±Δalt/H_C1
dvx, dvy relative horizontal velocity v_j - v_i / (2 v_max)                ±1
dist_h   horizontal distance / R_C1                                       [0, 2R/R_C1]
t_cpa    time to the horizontal closest approach, clipped to [0, T] / T   [0, 1]
miss_h   horizontal miss distance at that time / R_C2                     [0, 4]
sep_z    vertical separation ``|dz|`` / H_C2 (vertical speeds are not     [0, 4]
         observed, so it is the current one)
self     1 on the diagonal (the self-loop), else 0                        {0, 1}
======== ================================================================ ===========

Every feature is clipped to its range, so the inputs stay finite and bounded whatever the
positions (the straight-line CPA is that of ``marl_atc.sim.observation.cpa_blocks``; T is
``lookahead_s``, default ``SimConfig.cpa_lookahead_s`` = 300 s).  All relative features of the
self-loop are 0; the ``self`` flag gives it its own learnable score and message offset instead
of making it look like a pair at zero distance.

**Layer** (:class:`DenseEdgeGATLayer`), ``H`` heads of output width ``C`` (``F_out = H·C``),
score MLP of hidden width ``d`` shared by the heads::

    u_ij     = LeakyReLU(W_dst x_i + W_src x_j + W_e e_ij + b_e)                 # [..., M, M, d]
    s_ij^h   = a_h . u_ij                                                        # one a_h per head
    alpha_ij = softmax_j(s_ij^h) over present neighbours j of i plus i itself
    out_i    = concat_h sum_j alpha_ij^h (W_v^h x_j + W_ev^h e_ij) + b

The score is a one-hidden-layer MLP of ``(x_i, x_j, e_ij)`` (Brody et al.'s GATv2 with edge
features), so the ranking of ``i``'s neighbours depends on ``i``.  The heads share the hidden
layer and read it out with their own vectors ``a_h``: the pairwise tensor ``[..., M, M, d]`` is
the layer's main cost, and one shared, narrow (``att_dim`` d = 16 by default) hidden layer keeps
the net's cost and parameter count within 2x and 1.25x of the GAT's.  The message carries the
edge features too; ``sum_j alpha_ij^h W_ev^h e_ij`` is computed as ``W_ev^h (sum_j alpha_ij^h
e_ij)``, aggregating E = 10 numbers per head instead of C.  Masking follows
``marl_atc.models.layers``: adjacency ANDed with the mask on rows and columns, a self-loop on
every slot (empty rows are safe), the NaN-safe ``masked_softmax``, absent slots' outputs
exactly 0.

**Net** (:class:`EdgeGraphNet`): GraphNet's embedding MLP and output head, with the three
parallel graph layers (A_all, A_C1, A_C2) replaced by three ``DenseEdgeGATLayer`` sharing one
edge-feature tensor; ``forward(observation, mask, adj_all, adj_c1, adj_c2) -> [..., M,
out_dim]`` like ``GraphNet``, and like it, it runs on the present aircraft only by default
(``compact``; not under ``torch.vmap``).  Build either net from a ``ModelConfig`` with
``marl_atc.models.build_net``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from marl_atc.models.config import EDGE_GAT_LAYER, ModelConfig
from marl_atc.models.layers import _as_bool, masked_softmax, prepare_adjacency
from marl_atc.models.net import per_slot_forward
from marl_atc.sim.config import AirspaceConfig, SimConfig
from marl_atc.sim.observation import OWN_FEATURES

__all__ = ["EDGE_FEATURES", "DenseEdgeGATLayer", "EdgeGraphNet", "edge_features"]

#: Names of the per-pair edge features, in order (see the module notes).
EDGE_FEATURES = ("dx", "dy", "dz", "dvx", "dvy", "dist_h", "t_cpa", "miss_h", "sep_z", "self")

#: Clip of miss_h / R_C2 and sep_z / H_C2 (the observation's CPA features use the same bound).
_MISS_CLIP = 4.0

_IX = {name: OWN_FEATURES.index(name) for name in ("x", "y", "z", "sin_h", "cos_h", "s")}


def edge_features(own: Tensor, airspace: AirspaceConfig | None = None, *,
                  lookahead_s: float = SimConfig.cpa_lookahead_s) -> Tensor:
    """Relative geometry of every ordered pair, ``[..., M, M, len(EDGE_FEATURES)]``.

    Args:
        own: ``[..., M, F >= 9]`` observations; only the own features (the first 9, normalised
            as in ``marl_atc.sim.observation.own_features``) are read.  Must be finite (zero the
            padded rows first).
        airspace: the airspace whose constants normalised the observation (radius, altitude
            and speed envelope) and whose separation volumes C1 / C2 scale the features
            (default ``AirspaceConfig()``).
        lookahead_s: horizon T of the closest-approach time.

    Returns:
        ``e [..., M, M, E]``: ``e[..., i, j]`` describes ``j`` relative to receiver ``i``.
    """
    air = airspace if airspace is not None else AirspaceConfig()
    # float(): a config read from YAML may hold ints; the arithmetic below is written for floats.
    radius_m, alt_min_m, alt_max_m = (float(air.radius_m), float(air.alt_min_m),
                                      float(air.alt_max_m))
    speed_min_mps, speed_max_mps = float(air.speed_min_mps), float(air.speed_max_mps)
    c1_radius_m, c1_half_height_m = float(air.c1_radius_m), float(air.c1_half_height_m)
    c2_radius_m, c2_half_height_m = float(air.c2_radius_m), float(air.c2_half_height_m)
    lookahead_s = float(lookahead_s)
    alt_mid_m = 0.5 * (alt_min_m + alt_max_m)
    alt_half_m = 0.5 * (alt_max_m - alt_min_m)
    spd_mid_mps = 0.5 * (speed_min_mps + speed_max_mps)
    spd_half_mps = 0.5 * (speed_max_mps - speed_min_mps)
    x_m = own[..., _IX["x"]] * radius_m                                  # [..., M]
    y_m = own[..., _IX["y"]] * radius_m
    z_m = own[..., _IX["z"]] * alt_half_m + alt_mid_m
    speed_mps = own[..., _IX["s"]] * spd_half_mps + spd_mid_mps
    vx_mps = speed_mps * own[..., _IX["sin_h"]]                          # east
    vy_mps = speed_mps * own[..., _IX["cos_h"]]                          # north

    def rel(v: Tensor) -> Tensor:                                        # [..., M_i, M_j]: j - i
        return v.unsqueeze(-2) - v.unsqueeze(-1)

    dx_m, dy_m, dz_m = rel(x_m), rel(y_m), rel(z_m)
    dvx_mps, dvy_mps = rel(vx_mps), rel(vy_mps)
    # Horizontal CPA of the straight-line extrapolation (the torch twin of
    # sim.kinematics.horizontal_cpa).
    # The double where keeps value and gradient finite for pairs with equal velocities.
    vv = dvx_mps.square() + dvy_mps.square()
    moving = vv > 0
    t_s = -(dx_m * dvx_mps + dy_m * dvy_mps) / torch.where(moving, vv, torch.ones_like(vv))
    t_s = torch.where(moving, t_s, torch.zeros_like(t_s)).clamp(0.0, lookahead_s)
    mx_m, my_m = dx_m + t_s * dvx_mps, dy_m + t_s * dvy_mps

    def safe_norm(a: Tensor, b: Tensor) -> Tensor:                       # hypot, finite grad at 0
        sq = a.square() + b.square()
        pos = sq > 0
        return torch.where(pos, torch.where(pos, sq, torch.ones_like(sq)).sqrt(),
                           torch.zeros_like(sq))

    pos_clip = 2.0 * radius_m / c1_radius_m
    z_clip = (alt_max_m - alt_min_m) / c1_half_height_m
    v_scale = 2.0 * speed_max_mps
    m = own.shape[-2]
    self_flag = torch.eye(m, dtype=own.dtype, device=own.device).expand_as(dx_m)
    feats = [
        (dx_m / c1_radius_m).clamp(-pos_clip, pos_clip),
        (dy_m / c1_radius_m).clamp(-pos_clip, pos_clip),
        (dz_m / c1_half_height_m).clamp(-z_clip, z_clip),
        (dvx_mps / v_scale).clamp(-1.0, 1.0),
        (dvy_mps / v_scale).clamp(-1.0, 1.0),
        (safe_norm(dx_m, dy_m) / c1_radius_m).clamp(0.0, pos_clip),
        t_s / lookahead_s,
        (safe_norm(mx_m, my_m) / c2_radius_m).clamp(0.0, _MISS_CLIP),
        (dz_m.abs() / c2_half_height_m).clamp(0.0, _MISS_CLIP),
        self_flag,
    ]
    return torch.stack(feats, dim=-1)


class DenseEdgeGATLayer(nn.Module):
    """Dense masked multi-head dynamic attention with edge features (see the module notes).

    ``s_ij^h = a_h . LeakyReLU(W_dst x_i + W_src x_j + W_e e_ij + b_e)``, softmax over present
    neighbours ``j`` of ``i`` plus ``i``, ``out_i = concat_h sum_j alpha_ij^h (W_v^h x_j +
    W_ev^h e_ij) + b``.

    Args:
        in_dim: node feature width ``F_in``.
        out_dim: output width ``F_out`` = ``heads * C``; must be divisible by ``heads``.
        edge_dim: edge feature width ``E``.
        heads: attention heads ``H``, concatenated.
        att_dim: hidden width ``d`` of the score MLP (shared by the heads).
        negative_slope: LeakyReLU slope inside the score.
        bias: add a learnable bias after aggregation.
    """

    def __init__(self, in_dim: int, out_dim: int, edge_dim: int, heads: int = 4,
                 att_dim: int = 16, negative_slope: float = 0.2, bias: bool = True) -> None:
        super().__init__()
        if heads <= 0 or out_dim % heads != 0:
            raise ValueError(f"edge GAT out_dim={out_dim} must be divisible by heads={heads} "
                             "(> 0)")
        if att_dim <= 0 or edge_dim <= 0:
            raise ValueError(f"edge GAT att_dim={att_dim} and edge_dim={edge_dim} must be > 0")
        self.in_dim, self.out_dim, self.edge_dim = in_dim, out_dim, edge_dim
        self.heads, self.head_width, self.att_dim = heads, out_dim // heads, att_dim
        self.negative_slope = negative_slope
        # Rows: W_v (out_dim), W_dst (d), W_src (d) - one matmul projects all three.
        self.lin = nn.Linear(in_dim, out_dim + 2 * att_dim, bias=False)
        self.lin_edge = nn.Linear(edge_dim, att_dim)             # W_e, b_e
        self.att = nn.Parameter(torch.empty(heads, att_dim))     # a_h, one row per head
        self.lin_edge_msg = nn.Linear(edge_dim, out_dim, bias=False)  # W_ev
        self.bias = nn.Parameter(torch.zeros(out_dim)) if bias else None
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Glorot weights and attention vectors, zero biases (as ``DenseGATLayer``)."""
        d = self.att_dim
        w_v, w_dst, w_src = self.lin.weight.data.split([self.out_dim, d, d], dim=0)
        for w in (w_v, w_dst, w_src, self.lin_edge.weight, self.lin_edge_msg.weight):
            nn.init.xavier_uniform_(w)
        nn.init.zeros_(self.lin_edge.bias)
        bound = (6.0 / (self.heads + self.att_dim)) ** 0.5
        nn.init.uniform_(self.att, -bound, bound)
        if self.bias is not None:
            nn.init.zeros_(self.bias)

    def forward(self, x: Tensor, edge: Tensor, adj: Tensor, mask: Tensor) -> Tensor:
        """Attend over ``adj [..., M, M]``.

        Args:
            x: ``[..., M, F_in]`` node features, finite in absent rows.
            edge: ``[..., M, M, E]`` edge features, ``edge[..., i, j]`` of the pair j -> i; finite.
            adj: ``[..., M, M]`` adjacency (bool or 0/1), ``adj[..., i, j]``: j sends to i.
            mask: ``[..., M]`` bool presence.

        Returns:
            ``[..., M, F_out]``; rows of absent slots are exactly 0.
        """
        mask = _as_bool(mask)
        alpha, v = self._attend(x, edge, adj, mask)
        heads, width = self.heads, self.head_width
        v = v.unflatten(-1, (heads, width)).transpose(-3, -2)               # [..., H, M, C]
        out = torch.matmul(alpha, v).transpose(-3, -2)                      # [..., M, H, C]
        # sum_j alpha_ij^h W_ev^h e_ij = W_ev^h (sum_j alpha_ij^h e_ij): aggregate E, not C.
        e_agg = torch.matmul(alpha.transpose(-3, -2), edge)                 # [..., M, H, E]
        w_ev = self.lin_edge_msg.weight.view(heads, width, self.edge_dim)
        out = (out + torch.einsum("...hf,hcf->...hc", e_agg, w_ev)).flatten(-2)
        if self.bias is not None:
            out = out + self.bias
        return out * mask.unsqueeze(-1).to(out.dtype)

    def attention(self, x: Tensor, edge: Tensor, adj: Tensor, mask: Tensor) -> Tensor:
        """Attention weights ``alpha [..., H, M_i, M_j]`` of ``forward`` (rows sum to 1)."""
        return self._attend(x, edge, adj, _as_bool(mask))[0]

    def _attend(self, x: Tensor, edge: Tensor, adj: Tensor, mask: Tensor
                ) -> tuple[Tensor, Tensor]:
        """``(alpha [..., H, M, M], W_v x [..., M, F_out])``."""
        d = self.att_dim
        allowed = prepare_adjacency(adj, mask).unsqueeze(-3)               # [..., 1, M, M]
        v, q_dst, k_src = F.linear(x, self.lin.weight).split([self.out_dim, d, d], dim=-1)
        # [..., M_i, M_j, d]: receiver term (+ b_e) + sender term + pair term W_e e_ij, the
        # last accumulated by the matmul itself (addmm) rather than by a third pairwise pass.
        qk = (q_dst + self.lin_edge.bias).unsqueeze(-2) + k_src.unsqueeze(-3)
        hidden = torch.addmm(qk.reshape(-1, d), edge.reshape(-1, self.edge_dim),
                             self.lin_edge.weight.t()).view(qk.shape)
        hidden = F.leaky_relu(hidden, self.negative_slope)
        scores = F.linear(hidden, self.att).movedim(-1, -3).contiguous()    # [..., H, M, M]
        return masked_softmax(scores, allowed, dim=-1), v

    def extra_repr(self) -> str:
        return (f"{self.in_dim}, {self.out_dim}, edge_dim={self.edge_dim}, heads={self.heads}, "
                f"att_dim={self.att_dim}, negative_slope={self.negative_slope}, "
                f"bias={self.bias is not None}")


class EdgeGraphNet(nn.Module):
    """Embedding MLP -> three parallel edge-attention layers (A_all, A_C1, A_C2) -> head.

    Same structure, inputs and outputs as ``GraphNet``; the graph layers also see the relative
    geometry of every pair (:func:`edge_features`).

    Args:
        obs_dim: per-aircraft observation width ``F`` (>= 9: the own features come first).
        out_dim: per-aircraft output width (7 actor logits, 1 critic value).
        airspace: the airspace whose constants normalise the observation and size the
            separation volumes (default ``AirspaceConfig()``); must match the simulator's.  The
            net keeps a copy (:attr:`airspace`), so later edits of the caller's config do not
            change it.  The constants are not in the ``state_dict``: a checkpoint's net is
            rebuilt with the airspace it is given.
        layer: must be ``"edge_gat"`` (kept for ``GraphNet``'s constructor style).
        hidden_dims: embedding MLP widths; the last is the graph-layer width (default 64, 128).
        head_dim: hidden width of the output head (default 64).
        gat_heads: attention heads, concatenated; must divide ``hidden_dims[-1]``.
        gat_negative_slope: LeakyReLU slope inside the attention score.
        att_dim: hidden width of the attention-score MLP (shared by the heads).
        lookahead_s: horizon of the closest-approach time feature (``ModelConfig.edge_lookahead_s``;
            a model setting, not an airspace constant).
        compact: run on the present aircraft only (:func:`marl_atc.models.compact.compacted`,
            as ``GraphNet``); same outputs up to float rounding.  Skipped under ``torch.vmap``.

    Raises:
        TypeError: ``airspace`` is not an ``AirspaceConfig``.
        ValueError: invalid sizes, names or airspace (see ``ModelConfig.validate``,
            ``AirspaceConfig.validate``).
    """

    def __init__(self, obs_dim: int, out_dim: int, airspace: AirspaceConfig | None = None, *,
                 layer: str = EDGE_GAT_LAYER, hidden_dims: Sequence[int] = (64, 128),
                 head_dim: int = 64, gat_heads: int = 4, gat_negative_slope: float = 0.2,
                 att_dim: int = 16, lookahead_s: float = SimConfig.cpa_lookahead_s,
                 compact: bool = True) -> None:
        super().__init__()
        self.compact = compact
        if layer != EDGE_GAT_LAYER:
            raise ValueError(f"EdgeGraphNet layer must be {EDGE_GAT_LAYER!r}, got {layer!r}")
        cfg = ModelConfig(layer=layer, hidden_dims=list(hidden_dims), head_hidden_dim=head_dim,
                          gat_heads=gat_heads, gat_negative_slope=gat_negative_slope,
                          edge_att_dim=att_dim, edge_lookahead_s=lookahead_s)
        cfg.validate()
        for name, value in (("obs_dim", obs_dim), ("out_dim", out_dim)):
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if obs_dim < len(OWN_FEATURES):
            raise ValueError(f"EdgeGraphNet needs the {len(OWN_FEATURES)} own features first, "
                             f"got obs_dim={obs_dim}")
        if airspace is None:
            airspace = AirspaceConfig()
        elif not isinstance(airspace, AirspaceConfig):
            # A stored config's ``sim.airspace`` is a plain dict; say how to turn it into one.
            raise TypeError(f"EdgeGraphNet airspace must be an AirspaceConfig (or None), got "
                            f"{type(airspace).__name__}; build one with AirspaceConfig(**d)")
        airspace.validate()
        self.obs_dim, self.out_dim, self.layer = obs_dim, out_dim, layer
        #: The airspace of :func:`edge_features` (a private copy; not in the state_dict).
        self.airspace: AirspaceConfig = dataclasses.replace(airspace)
        #: Horizon of the closest-approach feature, seconds (not in the state_dict).
        self.lookahead_s: float = float(lookahead_s)

        embed: list[nn.Module] = []
        width = obs_dim
        for d in cfg.hidden_dims:
            embed += [nn.Linear(width, d), nn.ReLU()]
            width = d
        self.embed = nn.Sequential(*embed)
        # Order matches forward's (adj_all, adj_c1, adj_c2).
        self.graph_layers = nn.ModuleList(
            DenseEdgeGATLayer(width, width, len(EDGE_FEATURES), heads=gat_heads,
                              att_dim=att_dim, negative_slope=gat_negative_slope)
            for _ in range(3)
        )
        self.head = nn.Sequential(nn.Linear(width, head_dim), nn.ReLU(),
                                  nn.Linear(head_dim, out_dim))

    @classmethod
    def from_config(cls, obs_dim: int, out_dim: int, cfg: ModelConfig,
                    airspace: AirspaceConfig | None = None) -> EdgeGraphNet:
        """Build from a ``ModelConfig`` (``layer="edge_gat"``) and, optionally, the airspace
        whose constants normalise the observation (default ``AirspaceConfig()``)."""
        return cls(obs_dim, out_dim, **cls.config_kwargs(cfg, airspace))

    @staticmethod
    def config_kwargs(cfg: ModelConfig, airspace: AirspaceConfig | None = None
                      ) -> dict[str, Any]:
        """Constructor keyword arguments for ``cfg`` and ``airspace``."""
        air = airspace if airspace is not None else AirspaceConfig()
        return {**cfg.net_kwargs(), "airspace": air, "att_dim": cfg.edge_att_dim,
                "lookahead_s": float(cfg.edge_lookahead_s)}

    def forward(self, observation: Tensor, mask: Tensor, adj_all: Tensor, adj_c1: Tensor,
                adj_c2: Tensor) -> Tensor:
        """Per-aircraft outputs.

        Args:
            observation: ``[..., M, F]`` float (own features first).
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
        edge = edge_features(x, self.airspace, lookahead_s=self.lookahead_s)  # [..., M, M, E]
        e = self.embed(x)
        h = e
        for layer, adj in zip(self.graph_layers, adjs, strict=True):
            h = h + layer(e, edge, adj, mask)
        out = self.head(torch.relu(h))
        return out.masked_fill(~keep, 0.0)
