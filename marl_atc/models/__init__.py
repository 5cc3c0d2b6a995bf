"""Actor and critic networks with dense masked GAT / GCN layers (paper Fig. 4, docs/model.md §6).

``build_net(obs_dim, out_dim, cfg)`` returns the network ``cfg.layer`` names: ``GraphNet``
(``"gat"``, ``"gcn"``) or ``EdgeGraphNet`` (``"edge_gat"``, attention over relative-geometry
edge features).

Inputs per airspace, with any leading batch dims ``...``: ``observation [..., M, F]``,
``mask [..., M]`` (bool), ``adj_all``, ``adj_c1``, ``adj_c2`` ``[..., M, M]`` (bool).
Outputs ``[..., M, out_dim]`` with absent slots exactly 0.
"""

from marl_atc.models.config import EDGE_GAT_LAYER, MODEL_LAYERS, GraphLayerConfig, ModelConfig
from marl_atc.models.edge_net import EDGE_FEATURES, DenseEdgeGATLayer, EdgeGraphNet, edge_features
from marl_atc.models.ensemble import EnsembleActor
from marl_atc.models.factory import build_net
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
    "EDGE_FEATURES",
    "EDGE_GAT_LAYER",
    "GRAPH_LAYERS",
    "MODEL_LAYERS",
    "N_ACTIONS",
    "DenseEdgeGATLayer",
    "DenseGATLayer",
    "DenseGCNLayer",
    "EdgeGraphNet",
    "EnsembleActor",
    "GraphLayerConfig",
    "GraphNet",
    "ModelConfig",
    "build_graph_layer",
    "build_net",
    "edge_features",
    "make_actor_net",
    "make_critic_net",
    "masked_softmax",
    "prepare_adjacency",
]
