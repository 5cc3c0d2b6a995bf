"""The project's graph actor-critic on TorchRL's grouped TensorDict of the fixed-agent view.

TorchRL's ``PettingZooWrapper`` over ``marl_atc.parallel_env(..., fixed_agents=True)`` groups
the ``N`` slots as ``"slot"``: ``("slot", "observation") [*B, N, F + 1]`` (each slot's aircraft
observation, its ``F = obs.dim`` features, then the ``active`` flag,
:data:`marl_atc.env.fixed_agents.ACTIVE_INDEX`) and ``("slot", "action_mask") [*B, N, 7]``.  The
project's networks (:func:`marl_atc.models.build_net`: ``GraphNet`` for ``gat`` / ``gcn``,
``EdgeGraphNet`` for ``edge_gat``) take ``(observation [..., M, F], mask [..., M], adj_all,
adj_c1, adj_c2 [..., M, M])``.  :func:`slot_graph` turns the first into the second:

* **features**: the slot observation without its last column.  The fixed-agent view does not
  reorder anything: a slot's first ``F`` values are the aircraft's observation vector exactly as
  the simulator computes it (9 own features, then the K intruders' blocks, then the opt-in
  extras), which is the flat per-aircraft vector the nets were built for; nothing to reshape.
* **mask**: ``active > 0``.  An empty slot observes zeros and may only take no-op.
* **adjacency**: the graph the nets run on is not part of the observation, so it is rebuilt from
  the own features every observation starts with: ``x, y`` (/ radius) and ``z`` (centred and
  scaled by the altitude envelope) give back each aircraft's position, and the three matrices
  follow the simulator's rule (``BatchedAirspace.adjacency``): ``adj_all`` every pair of present
  aircraft, ``adj_c1`` / ``adj_c2`` the pairs within the C1 / C2 cylinder (horizontal distance
  < radius and vertical distance < half-height), no self-loops.  The positions come back from
  float32 features: horizontally up to ~2 cm off in a 150 km sector, vertically ~0.1 mm.  A
  vertical distance of exactly the half-height is common (altitudes sit on the 100 m grid) and
  must stay outside, so the vertical test has a 1 mm margin (:data:`Z_TIE_MARGIN_M`); a pair
  less than 1 mm inside vertically, or within centimetres of the radius, may therefore land on
  the other side of the edge.  Elsewhere the matrices are the simulator's own
  (``tests/test_torchrl_graph_policy.py`` checks them against it over an episode).

:class:`SlotGraphNet` wraps one such net behind that conversion: a plain ``nn.Module`` from the
slot observation to per-slot outputs, so it goes straight into a ``TensorDictModule``;
:func:`slot_actor` and :func:`slot_critic` make the ``ProbabilisticActor`` (masked categorical
over the action mask) and ``ValueOperator`` of TorchRL's MAPPO recipe from it (or from any other
per-slot network, the MLP of ``train/torchrl_mappo.py`` included).

Absent slots affect nothing: they are masked out of every adjacency and of the nets' inputs
(the nets zero their rows before the first layer and ignore them as senders), and their outputs
are exactly 0, so with their only-no-op action mask their log-probability is 0.

The inner net is the project's own class with the project's parameter names: its
``state_dict`` is a ``marl_atc`` checkpoint's ``"actor"`` / ``"critic"`` entry, and
:func:`marl_atc.baselines.checkpoint.load_actor` rebuilds it for the project's evaluation.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from tensordict.nn import TensorDictModule
from torch import Tensor, nn
from torchrl.modules import MaskedCategorical, ProbabilisticActor, ValueOperator

from marl_atc.env.fixed_agents import ACTIVE_INDEX
from marl_atc.models import ModelConfig, build_net
from marl_atc.sim.config import AirspaceConfig
from marl_atc.sim.observation import OWN_FEATURES

__all__ = ["SLOT_GROUP", "Z_TIE_MARGIN_M", "SlotGraph", "SlotGraphNet", "slot_actor",
           "slot_critic", "slot_graph"]

#: The group name TorchRL's ``PettingZooWrapper`` gives the fixed-agent view's ``slot_<k>``
#: agents.
SLOT_GROUP = "slot"

_X, _Y, _Z = (OWN_FEATURES.index(name) for name in ("x", "y", "z"))
#: Metres added to a pair's rebuilt vertical distance before the strict ``<`` half-height test
#: (:func:`slot_graph`): 10x float32's error on the rebuilt altitude difference.
Z_TIE_MARGIN_M = 1e-3


class SlotGraph(NamedTuple):
    """A graph net's inputs from slot observations (:func:`slot_graph`)."""

    features: Tensor   # [..., N, F] per-aircraft observation
    mask: Tensor       # [..., N] bool, the slot holds an aircraft
    adj_all: Tensor    # [..., N, N] bool, every pair of present aircraft
    adj_c1: Tensor     # [..., N, N] bool, pairs inside C1
    adj_c2: Tensor     # [..., N, N] bool, pairs inside C2


def slot_graph(observation: Tensor, airspace: AirspaceConfig) -> SlotGraph:
    """The graph-net inputs of slot observations ``[..., N, F + 1]`` (module docstring).

    ``airspace``: the geometry the observations were made in (the env's
    ``config.airspace``), whose constants undo the own features' normalisation.
    """
    features = observation[..., :ACTIVE_INDEX]
    mask = observation[..., ACTIVE_INDEX] > 0.5
    # float64: the cylinder tests compare metres, and float32 differences of 1e5 m positions
    # would add their own rounding to that of the features.
    own = features.detach().to(torch.float64)
    alt_mid = 0.5 * (airspace.alt_min_m + airspace.alt_max_m)
    alt_half = 0.5 * (airspace.alt_max_m - airspace.alt_min_m)
    x = own[..., _X] * airspace.radius_m
    y = own[..., _Y] * airspace.radius_m
    z = own[..., _Z] * alt_half + alt_mid
    dx = x.unsqueeze(-2) - x.unsqueeze(-1)          # [..., i, j] = x_j - x_i, as the core
    dy = y.unsqueeze(-2) - y.unsqueeze(-1)
    hd = torch.sqrt(dx * dx + dy * dy)
    dz = (z.unsqueeze(-2) - z.unsqueeze(-1)).abs()
    n = mask.shape[-1]
    off_diag = ~torch.eye(n, dtype=torch.bool, device=mask.device)
    adj_all = mask.unsqueeze(-1) & mask.unsqueeze(-2) & off_diag
    # Altitudes sit on the alt_step_m grid most of the time, so a vertical distance of exactly
    # the half-height (outside, for the core's strict <) is common; the margin keeps float32's
    # ~0.1 mm error on z from turning it into an inside.
    dz = dz + Z_TIE_MARGIN_M
    adj_c1 = adj_all & (hd < airspace.c1_radius_m) & (dz < airspace.c1_half_height_m)
    adj_c2 = adj_all & (hd < airspace.c2_radius_m) & (dz < airspace.c2_half_height_m)
    return SlotGraph(features, mask, adj_all, adj_c1, adj_c2)


class SlotGraphNet(nn.Module):
    """A project graph net on slot observations: ``[..., N, F + 1]`` -> ``[..., N, out_dim]``.

    Args:
        net: a net of :func:`marl_atc.models.build_net` (``forward(observation, mask,
            adj_all, adj_c1, adj_c2)``), built for ``F`` features per aircraft.
        airspace: the env's geometry (:func:`slot_graph`); default ``AirspaceConfig()``.

    Rows of empty slots are exactly 0.  ``net`` is kept as :attr:`net`, unchanged.
    """

    def __init__(self, net: nn.Module, airspace: AirspaceConfig | None = None) -> None:
        super().__init__()
        self.net = net
        self.airspace = airspace if airspace is not None else AirspaceConfig()

    @classmethod
    def build(cls, slot_obs_dim: int, out_dim: int, model: ModelConfig | None = None,
              airspace: AirspaceConfig | None = None) -> SlotGraphNet:
        """Build the net ``model`` names (default ``ModelConfig()``, the paper's GAT) for slot
        observations of width ``slot_obs_dim`` (``F + 1``, the env's observation spec) and
        ``out_dim`` outputs (7 logits, 1 value), with the project's own factory."""
        if slot_obs_dim < 2:
            raise ValueError(f"slot_obs_dim must be F + 1 >= 2 (the aircraft's features and "
                             f"the active flag), got {slot_obs_dim}")
        model = model if model is not None else ModelConfig()
        return cls(build_net(slot_obs_dim - 1, out_dim, model, airspace), airspace)

    def forward(self, observation: Tensor) -> Tensor:
        """``observation [..., N, F + 1]`` -> ``[..., N, out_dim]``."""
        g = slot_graph(observation, self.airspace)
        return self.net(g.features, g.mask, g.adj_all, g.adj_c1, g.adj_c2)


def slot_actor(logits_net: nn.Module, group: str = SLOT_GROUP,
               log_prob_key: tuple[str, str] | None = None) -> ProbabilisticActor:
    """TorchRL's masked-categorical actor over a per-slot logits network.

    Reads ``(group, "observation") [*B, N, F + 1]`` and ``(group, "action_mask") [*B, N, 7]``;
    writes ``(group, "logits")``, ``(group, "action") [*B, N]`` and ``log_prob_key`` (default
    ``(group, "action_log_prob")``) ``[*B, N]``.  A masked action has probability 0 (its logit
    is replaced by the smallest float); an empty slot, only no-op allowed, takes it with
    log-probability 0, so it adds no policy gradient.
    """
    logits = TensorDictModule(logits_net, in_keys=[(group, "observation")],
                              out_keys=[(group, "logits")])
    return ProbabilisticActor(logits, in_keys={"logits": (group, "logits"),
                                               "mask": (group, "action_mask")},
                              out_keys=[(group, "action")], distribution_class=MaskedCategorical,
                              return_log_prob=True,
                              log_prob_key=log_prob_key or (group, "action_log_prob"))


def slot_critic(value_net: nn.Module, group: str = SLOT_GROUP) -> ValueOperator:
    """TorchRL's ``ValueOperator`` over a per-slot value network: ``(group, "observation")
    [*B, N, F + 1]`` -> ``(group, "state_value") [*B, N, 1]``."""
    return ValueOperator(value_net, in_keys=[(group, "observation")],
                         out_keys=[(group, "state_value")])

