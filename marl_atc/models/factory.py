"""``build_net``: the actor / critic network class that ``ModelConfig.layer`` names.

``"gat"`` and ``"gcn"`` give the paper's ``GraphNet``; ``"edge_gat"`` gives ``EdgeGraphNet``
(relative-geometry edge features, ``marl_atc.models.edge_net``).  Both map
``(observation [..., M, F], mask [..., M], adj_all, adj_c1, adj_c2 [..., M, M])`` to
``[..., M, out_dim]``.
"""

from __future__ import annotations

from torch import nn

from marl_atc.models.config import EDGE_GAT_LAYER, ModelConfig
from marl_atc.models.edge_net import EdgeGraphNet
from marl_atc.models.net import GraphNet
from marl_atc.sim.config import AirspaceConfig

__all__ = ["build_net"]


def build_net(obs_dim: int, out_dim: int, cfg: ModelConfig,
              airspace: AirspaceConfig | None = None) -> nn.Module:
    """The network ``cfg`` describes: ``[..., M, obs_dim]`` -> ``[..., M, out_dim]``.

    Args:
        obs_dim: per-aircraft observation width.
        out_dim: per-aircraft output width (7 actor logits, 1 critic value).
        cfg: the model config; ``cfg.layer`` picks the class.
        airspace: ``edge_gat`` only: the airspace whose constants normalise the observation,
            passed whole to ``EdgeGraphNet`` (default ``AirspaceConfig()``); ignored by
            ``GraphNet``.  The net's airspace constants are not in its ``state_dict``, so a net
            rebuilt from a checkpoint needs the airspace the run was trained in.

    Raises:
        ValueError: invalid ``cfg`` (see ``ModelConfig.validate``).
    """
    cfg.validate()
    if cfg.layer == EDGE_GAT_LAYER:
        return EdgeGraphNet.from_config(obs_dim, out_dim, cfg, airspace)
    return GraphNet.from_config(obs_dim, out_dim, cfg)
