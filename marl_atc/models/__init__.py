"""Actor and critic networks with dense masked GAT / GCN layers (paper Fig. 4, SPEC §6).

Inputs per airspace, with any leading batch dims ``...``: ``observation [..., M, F]``,
``mask [..., M]`` (bool), ``adj_all``, ``adj_c1``, ``adj_c2`` ``[..., M, M]`` (bool).
Outputs ``[..., M, out_dim]`` with absent slots exactly 0.
"""

from marl_atc.models.config import GraphLayerConfig, ModelConfig
from marl_atc.models.layers import (
    GRAPH_LAYERS,
    DenseGATLayer,
    DenseGCNLayer,
    build_graph_layer,
    masked_softmax,
    prepare_adjacency,
)
from marl_atc.models.net import N_ACTIONS, GraphNet, make_actor_net, make_critic_net

__all__ = [
    "GRAPH_LAYERS",
    "N_ACTIONS",
    "DenseGATLayer",
    "DenseGCNLayer",
    "GraphLayerConfig",
    "GraphNet",
    "ModelConfig",
    "build_graph_layer",
    "make_actor_net",
    "make_critic_net",
    "masked_softmax",
    "prepare_adjacency",
]
