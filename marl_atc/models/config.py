"""Typed configuration of the actor/critic networks (docs/model.md §6).

Plain dataclass (no Hydra import); list fields use ``list[int]`` with a ``default_factory`` so a
Hydra structured-config schema can be built from it later.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from marl_atc.models.layers import GRAPH_LAYERS
from marl_atc.sim.config import CPA_LOOKAHEAD_S

__all__ = ["EDGE_GAT_LAYER", "MODEL_LAYERS", "GraphLayerConfig", "ModelConfig"]

#: ``model.layer`` of ``marl_atc.models.edge_net.EdgeGraphNet`` (edge-feature attention).
EDGE_GAT_LAYER = "edge_gat"
#: Every valid ``model.layer``: the ``GraphNet`` layers of ``GRAPH_LAYERS`` and ``"edge_gat"``.
MODEL_LAYERS = (*sorted(GRAPH_LAYERS), EDGE_GAT_LAYER)


@dataclass
class ModelConfig:
    """Fig. 4 network: embedding MLP, three parallel graph layers, output head.

    Attributes:
        layer: graph layer name, one of ``MODEL_LAYERS``: a key of ``GRAPH_LAYERS`` (``"gat"``,
            ``"gcn"``: ``GraphNet``) or ``"edge_gat"`` (``EdgeGraphNet``, relative-geometry edge
            features); ``marl_atc.models.build_net`` picks the class.
        hidden_dims: embedding MLP widths; the last one is also the graph-layer width.
        head_hidden_dim: width of the hidden layer of the output head.
        gat_heads: GAT attention heads, concatenated; must divide ``hidden_dims[-1]``.
        gat_negative_slope: LeakyReLU slope of the GAT attention logits.
        edge_att_dim: ``edge_gat`` only: hidden width of the attention-score MLP (all heads).
        edge_lookahead_s: ``edge_gat`` only: horizon of the closest-approach time feature.
    """

    layer: str = "gat"
    hidden_dims: list[int] = field(default_factory=lambda: [64, 128])
    head_hidden_dim: int = 64
    gat_heads: int = 4
    gat_negative_slope: float = 0.2
    edge_att_dim: int = 16
    edge_lookahead_s: float = CPA_LOOKAHEAD_S

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        if not isinstance(self.layer, str):
            raise ValueError(f"model.layer must be a string, got {self.layer!r}")
        if self.layer not in MODEL_LAYERS:
            raise ValueError(f"unknown graph layer {self.layer!r}; valid layers: "
                             f"{list(MODEL_LAYERS)}")
        dims = list(self.hidden_dims)
        if not dims:
            raise ValueError("model.hidden_dims must not be empty")
        for d in dims:
            if isinstance(d, bool) or not isinstance(d, int) or d <= 0:
                raise ValueError(f"model.hidden_dims must be positive integers, got {dims!r}")
        h = self.head_hidden_dim
        if isinstance(h, bool) or not isinstance(h, int) or h <= 0:
            raise ValueError(f"model.head_hidden_dim must be a positive integer, got {h!r}")
        k = self.gat_heads
        if isinstance(k, bool) or not isinstance(k, int) or k <= 0:
            raise ValueError(f"model.gat_heads must be a positive integer, got {k!r}")
        if self.layer in ("gat", EDGE_GAT_LAYER) and dims[-1] % k != 0:
            raise ValueError(f"model.hidden_dims[-1]={dims[-1]} must be divisible by "
                             f"model.gat_heads={k}")
        s = self.gat_negative_slope
        if not isinstance(s, (int, float)) or not math.isfinite(s) or s < 0:
            raise ValueError(f"model.gat_negative_slope must be a finite number >= 0, got {s!r}")
        a = self.edge_att_dim
        if isinstance(a, bool) or not isinstance(a, int) or a <= 0:
            raise ValueError(f"model.edge_att_dim must be a positive integer, got {a!r}")
        t = self.edge_lookahead_s
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) \
                or t <= 0:
            raise ValueError(f"model.edge_lookahead_s must be a finite number > 0, got {t!r}")

    def net_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``GraphNet`` / ``make_actor_net`` / ``make_critic_net``.

        ``EdgeGraphNet`` takes these plus its own (``EdgeGraphNet.config_kwargs``).
        """
        return {
            "layer": self.layer,
            "hidden_dims": tuple(self.hidden_dims),
            "head_dim": self.head_hidden_dim,
            "gat_heads": self.gat_heads,
            "gat_negative_slope": float(self.gat_negative_slope),
        }


# Alias: the brief allowed either name; both refer to the same schema.
GraphLayerConfig = ModelConfig
