"""Tests of the edge-feature attention net (``model.layer=edge_gat``, ``marl_atc.models.edge_net``).

Edge features against a plain-Python pair loop and the simulator's CPA; equivariance, padding
and masking contracts of ``DenseEdgeGATLayer`` / ``EdgeGraphNet``; model selection through
``ModelConfig`` / ``build_net`` / Hydra; and a tiny training run through the real pipeline.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from marl_atc.models import (
    EDGE_FEATURES,
    MODEL_LAYERS,
    DenseEdgeGATLayer,
    EdgeGraphNet,
    GraphNet,
    ModelConfig,
    build_net,
    edge_features,
)
from marl_atc.sim.config import AirspaceConfig
from marl_atc.sim.observation import cpa_blocks, own_features
from marl_atc.training.config import TrainConfig, TrainingConfig

AIR = AirspaceConfig()
LOOKAHEAD_S = 300.0
OBS_DIM = 9


pytestmark = pytest.mark.usefixtures("one_torch_thread")


# --------------------------------------------------------------------------- helpers

def fake_sim(b=2, m=6, seed=0, present_p=0.8):
    """A state with the attributes ``own_features`` / ``cpa_blocks`` read, inside the envelope."""
    rng = np.random.default_rng(seed)
    r = AIR.radius_m * np.sqrt(rng.uniform(0, 1, (b, m)))
    phi = rng.uniform(0, 2 * np.pi, (b, m))
    sim = SimpleNamespace(
        x_m=r * np.cos(phi), y_m=r * np.sin(phi),
        z_m=rng.uniform(AIR.alt_min_m, AIR.alt_max_m, (b, m)),
        heading_deg=rng.uniform(0, 360, (b, m)),
        speed_mps=rng.uniform(AIR.speed_min_mps, AIR.speed_max_mps, (b, m)),
        vz_mps=np.zeros((b, m)),
        present=rng.uniform(0, 1, (b, m)) < present_p,
    )
    zeros = np.zeros((b, m))
    sim.diffs = lambda: (zeros, zeros, zeros)
    return sim


def add_special_pairs(sim):
    """Overwrite airspace 0's first slots with edge cases: a close head-on pair (CPA inside
    the lookahead), an identical-velocity pair (no relative motion), a far pair."""
    sim.present[0, :] = True
    sim.x_m[0, :4] = [0.0, 20_000.0, -50_000.0, 140_000.0]
    sim.y_m[0, :4] = [0.0, 1_000.0, -50_000.0, -60_000.0]
    sim.z_m[0, :4] = [8000.0, 8300.0, 8000.0, 6000.0]
    sim.heading_deg[0, :4] = [90.0, 270.0, 90.0, 90.0]      # 0 and 1 converge head-on
    sim.speed_mps[0, :4] = [230.0, 240.0, 230.0, 230.0]     # 0, 2, 3 share one velocity
    return sim


def reference_edges(sim, b):
    """Plain-Python loop over ordered pairs (i receives from j) of airspace ``b``."""
    m = sim.present.shape[1]
    pos_clip = 2 * AIR.radius_m / AIR.c1_radius_m
    z_clip = (AIR.alt_max_m - AIR.alt_min_m) / AIR.c1_half_height_m
    out = np.zeros((m, m, len(EDGE_FEATURES)))
    for i in range(m):
        for j in range(m):
            hi, hj = math.radians(sim.heading_deg[b, i]), math.radians(sim.heading_deg[b, j])
            dx = sim.x_m[b, j] - sim.x_m[b, i]
            dy = sim.y_m[b, j] - sim.y_m[b, i]
            dz = sim.z_m[b, j] - sim.z_m[b, i]
            dvx = sim.speed_mps[b, j] * math.sin(hj) - sim.speed_mps[b, i] * math.sin(hi)
            dvy = sim.speed_mps[b, j] * math.cos(hj) - sim.speed_mps[b, i] * math.cos(hi)
            vv = dvx * dvx + dvy * dvy
            t = 0.0 if vv == 0 else min(max(-(dx * dvx + dy * dvy) / vv, 0.0), LOOKAHEAD_S)
            miss = math.hypot(dx + t * dvx, dy + t * dvy)

            def clip(v, lo, hi_):
                return min(max(v, lo), hi_)

            out[i, j] = [
                clip(dx / AIR.c1_radius_m, -pos_clip, pos_clip),
                clip(dy / AIR.c1_radius_m, -pos_clip, pos_clip),
                clip(dz / AIR.c1_half_height_m, -z_clip, z_clip),
                clip(dvx / (2 * AIR.speed_max_mps), -1, 1),
                clip(dvy / (2 * AIR.speed_max_mps), -1, 1),
                clip(math.hypot(dx, dy) / AIR.c1_radius_m, 0, pos_clip),
                t / LOOKAHEAD_S,
                clip(miss / AIR.c2_radius_m, 0, 4),
                clip(abs(dz) / AIR.c2_half_height_m, 0, 4),
                1.0 if i == j else 0.0,
            ]
    return out


def make_inputs(lead=(4,), m=7, obs_dim=OBS_DIM, p_present=0.7, seed=0):
    """Random airspaces honouring the data contract: symmetric, no self-loops, masked."""
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(*lead, m, obs_dim, generator=g) * 0.6
    mask = torch.rand(*lead, m, generator=g) < p_present
    keep = mask.unsqueeze(-1) & mask.unsqueeze(-2) & ~torch.eye(m, dtype=torch.bool)
    adjs = []
    for p in (0.8, 0.5, 0.25):
        a = torch.rand(*lead, m, m, generator=g) < p
        adjs.append((a | a.transpose(-1, -2)) & keep)
    return obs, mask, *adjs


def make_net(out_dim=7, seed=0, **kw):
    torch.manual_seed(seed)
    net = EdgeGraphNet(OBS_DIM, out_dim, **kw)
    # Non-zero biases so that the "absent rows are exactly 0" checks are not trivially met.
    with torch.no_grad():
        for mod in net.graph_layers:
            mod.bias.normal_(0.0, 0.5)
            mod.lin_edge.bias.normal_(0.0, 0.5)
    return net


# --------------------------------------------------------------------------- edge features

def test_edge_features_match_python_loop():
    sim = add_special_pairs(fake_sim(b=3, m=6, seed=3))
    sim.present[1, [2, 5]] = False
    obs = torch.from_numpy(own_features(sim, AIR))                      # float64 [B, M, 9]
    got = edge_features(obs, lookahead_s=LOOKAHEAD_S).numpy()
    assert got.shape == (3, 6, 6, len(EDGE_FEATURES))
    assert not sim.present.all()
    for b in range(3):
        # Absent slots' observations are zeros, not their (stale) state: present pairs only.
        pair = sim.present[b][:, None] & sim.present[b][None, :]
        np.testing.assert_allclose(got[b][pair], reference_edges(sim, b)[pair], rtol=1e-7,
                                   atol=1e-9)
    # The edge cases did what they were built for: 0 and 1 converge within the lookahead and
    # miss by ~1 km, same-velocity pairs have t = 0, the far pair is clipped.
    t = EDGE_FEATURES.index("t_cpa")
    assert 0 < got[0, 0, 1, t] < 1 and got[0, 0, 1, EDGE_FEATURES.index("miss_h")] < 0.2
    assert got[0, 0, 2, t] == 0 and got[0, 0, 3, t] == 0
    assert got[0, 2, 3, EDGE_FEATURES.index("miss_h")] == 4.0
    # float32 (what the nets see) agrees to float32 precision.
    got32 = edge_features(obs.float(), lookahead_s=LOOKAHEAD_S).numpy()
    np.testing.assert_allclose(got32, got, atol=2e-4)


def test_edge_cpa_agrees_with_simulator_cpa():
    sim = add_special_pairs(fake_sim(b=2, m=8, seed=5))
    e = edge_features(torch.from_numpy(own_features(sim, AIR))).numpy()
    t_s, miss_h_m, _, _ = cpa_blocks(sim, AIR, LOOKAHEAD_S)
    pair = sim.present[:, :, None] & sim.present[:, None, :]
    np.testing.assert_allclose(e[..., EDGE_FEATURES.index("t_cpa")][pair],
                               (t_s / LOOKAHEAD_S)[pair], atol=1e-9)
    np.testing.assert_allclose(e[..., EDGE_FEATURES.index("miss_h")][pair],
                               np.clip(miss_h_m / AIR.c2_radius_m, 0, 4)[pair], atol=1e-9)


def test_edge_features_read_only_own_features_and_custom_constants():
    sim = fake_sim(b=2, m=5, seed=7, present_p=1.0)
    own = torch.from_numpy(own_features(sim, AIR))
    full = torch.cat([own, torch.randn(2, 5, 14, dtype=own.dtype)], dim=-1)   # + intruders
    torch.testing.assert_close(edge_features(full), edge_features(own))
    # Other constants: the un-normalisation follows them (a bigger airspace scales offsets).
    big = edge_features(own, AirspaceConfig(radius_m=2 * AIR.radius_m))
    i = EDGE_FEATURES.index("dx")
    inside = edge_features(own)[..., i].abs() < 4      # both unclipped after doubling
    torch.testing.assert_close(big[..., i][inside], 2 * edge_features(own)[..., i][inside])


def test_edge_features_finite_bounded_and_translation_invariant():
    g = torch.Generator().manual_seed(0)
    wild = torch.randn(3, 9, 9, generator=g) * 50          # far outside any real envelope
    e = edge_features(wild)
    assert torch.isfinite(e).all() and e.abs().max() <= 10
    sim = fake_sim(b=2, m=6, seed=1, present_p=1.0)
    a = edge_features(torch.from_numpy(own_features(sim, AIR)))
    # Shifting every aircraft by one offset changes nothing relative.
    shifted = SimpleNamespace(**{**vars(sim), "x_m": sim.x_m + 20_000.0,
                                 "y_m": sim.y_m - 15_000.0, "z_m": sim.z_m + 300.0})
    b = edge_features(torch.from_numpy(own_features(shifted, AIR)))
    torch.testing.assert_close(a, b, atol=1e-9, rtol=0)
    diag = torch.diagonal(a, dim1=-3, dim2=-2)                          # [B, E, M]
    assert (diag[:, :-1] == 0).all() and (diag[:, -1] == 1).all()


def test_edge_features_gradient_finite_at_coincident_pairs():
    own = torch.zeros(2, 4, 9, requires_grad=True)           # all coincident, equal velocity
    edge_features(own).sum().backward()
    assert torch.isfinite(own.grad).all()


# --------------------------------------------------------------------------- layer / net

@pytest.mark.parametrize("compact", [False, True])
def test_permutation_equivariance(compact):
    net = make_net(compact=compact)
    obs, mask, *adjs = make_inputs()
    out = net(obs, mask, *adjs)
    perm = torch.randperm(obs.shape[-2], generator=torch.Generator().manual_seed(1))
    out_p = net(obs[:, perm], mask[:, perm], *(a[:, perm][:, :, perm] for a in adjs))
    torch.testing.assert_close(out_p, out[:, perm], atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("compact", [False, True])
def test_padding_invariance_and_absent_rows_zero(compact):
    net = make_net(compact=compact)
    obs, mask, *adjs = make_inputs(m=6)
    out = net(obs, mask, *adjs)
    assert (out[~mask] == 0).all() and (out[mask] != 0).any()
    # Three extra absent slots with garbage (NaN, inf) observations, claimed edges included.
    pad = 3
    b, m = mask.shape
    obs_p = torch.cat([obs, torch.full((b, pad, OBS_DIM), float("nan"))], dim=1)
    obs_p[:, -1] = float("inf")
    mask_p = torch.cat([mask, torch.zeros(b, pad, dtype=torch.bool)], dim=1)
    adjs_p = []
    for a in adjs:
        big = torch.ones(b, m + pad, m + pad, dtype=torch.bool)   # absent slots "connected"
        big[:, :m, :m] = a
        adjs_p.append(big)
    out_p = net(obs_p, mask_p, *adjs_p)
    torch.testing.assert_close(out_p[:, :m], out, atol=1e-5, rtol=1e-5)
    assert (out_p[:, m:] == 0).all()


@pytest.mark.parametrize("compact", [False, True])
def test_nan_safe_empty_rows_and_all_absent(compact):
    net = make_net(compact=compact)
    obs, mask, *adjs = make_inputs(m=6)
    obs = obs.clone()
    obs[~mask] = float("nan")
    mask[0] = False                                   # one airspace with no aircraft at all
    empty = [torch.zeros_like(a) for a in adjs]       # nobody has a neighbour
    obs.requires_grad_(True)
    for a in (adjs, empty):
        net.zero_grad()
        out = net(obs, mask, *a)
        assert torch.isfinite(out).all() and (out[~mask] == 0).all()
        out.square().sum().backward()
        assert torch.isfinite(obs.grad).all() and (obs.grad[~mask] == 0).all()
        for name, p in net.named_parameters():
            assert p.grad is not None and torch.isfinite(p.grad).all(), name
        obs.grad = None


def test_gradients_reach_every_parameter():
    net = make_net(compact=False)
    obs, mask, *adjs = make_inputs()
    net(obs, mask, *adjs).square().sum().backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name


def test_output_of_i_depends_on_relative_geometry_of_j():
    """Moving j changes i's output when j is i's neighbour, and only then."""
    sim = fake_sim(b=1, m=3, seed=2, present_p=1.0)
    obs = torch.from_numpy(own_features(sim, AIR)).float()
    mask = torch.ones(1, 3, dtype=torch.bool)
    pair = torch.zeros(1, 3, 3, dtype=torch.bool)
    pair[0, 0, 1] = pair[0, 1, 0] = True                    # 0 <-> 1; 2 alone
    net = make_net(compact=False)
    moved = obs.clone()
    moved[0, 1, 0] += 0.05                                  # j = 1 moves 7.5 km east
    for adjs in ((pair, pair, pair), (pair, torch.zeros_like(pair), torch.zeros_like(pair))):
        base, after = net(obs, mask, *adjs), net(moved, mask, *adjs)
        assert (base[0, 0] - after[0, 0]).abs().max() > 1e-4      # i = 0 sees it
        torch.testing.assert_close(base[0, 2], after[0, 2], atol=0, rtol=0)   # 2 does not
    # Through the edge features alone: same node features, only the geometry moved.
    layer = DenseEdgeGATLayer(8, 8, len(EDGE_FEATURES), heads=2, att_dim=4)
    x = torch.randn(1, 3, 8)
    e0 = edge_features(obs)
    e1 = edge_features(moved)
    assert (layer(x, e0, pair, mask)[0, 0] - layer(x, e1, pair, mask)[0, 0]).abs().max() > 1e-5


def test_attention_is_dynamic():
    """Unlike GAT, two receivers can rank the same two senders differently."""
    torch.manual_seed(0)
    layer = DenseEdgeGATLayer(4, 4, len(EDGE_FEATURES), heads=1, att_dim=8)
    with torch.no_grad():
        layer.lin.weight.zero_()                                   # node terms out
        layer.lin_edge_msg.weight.zero_()
    sim = fake_sim(b=1, m=4, seed=9, present_p=1.0)
    e = edge_features(torch.from_numpy(own_features(sim, AIR)).float())
    adj = ~torch.eye(4, dtype=torch.bool).unsqueeze(0)
    with torch.no_grad():
        alpha = layer.attention(torch.zeros(1, 4, 4), e, adj, torch.ones(1, 4, dtype=torch.bool))
    alpha = alpha[0, 0]                                              # [M, M]
    assert torch.isfinite(alpha).all()
    np.testing.assert_allclose(alpha.sum(-1).numpy(), 1.0, rtol=1e-6)
    # GAT's weight ratio of two common senders is the same for every receiver; here the pair
    # geometry sets it, so receivers 0 and 1 weigh senders 2 and 3 differently.
    assert not torch.allclose(alpha[0, 2] / alpha[0, 3], alpha[1, 2] / alpha[1, 3])


def test_vmap_matches_batched_and_compact_matches_dense():
    obs, mask, *adjs = make_inputs(lead=(5,))
    dense = make_net(compact=False)
    compact = make_net(compact=True)
    out = dense(obs, mask, *adjs)
    torch.testing.assert_close(torch.vmap(dense)(obs, mask, *adjs), out, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(torch.vmap(compact)(obs, mask, *adjs), out, atol=1e-5,
                               rtol=1e-5)
    torch.testing.assert_close(compact(obs, mask, *adjs), out, atol=1e-5, rtol=1e-5)
    # Any leading dims, including none.
    torch.testing.assert_close(dense(obs[0], mask[0], *(a[0] for a in adjs)), out[0])
    two = dense(obs.view(5, 1, 7, 9), mask.view(5, 1, 7), *(a.view(5, 1, 7, 7) for a in adjs))
    torch.testing.assert_close(two[:, 0], out)


def test_shape_and_argument_errors():
    net = make_net()
    obs, mask, *adjs = make_inputs()
    with pytest.raises(ValueError):
        net(obs[..., :4], mask, *adjs)
    with pytest.raises(ValueError):
        net(obs, mask[..., :4], *adjs)
    with pytest.raises(ValueError):
        net(obs, mask, adjs[0][..., :4], *adjs[1:])
    for bad in (dict(obs_dim=8), dict(layer="gat"), dict(gat_heads=3), dict(att_dim=0),
                dict(lookahead_s=0.0), dict(airspace=AirspaceConfig(c2_radius_m=-1.0))):
        kw = {"obs_dim": OBS_DIM, **bad}
        with pytest.raises(ValueError):
            EdgeGraphNet(kw.pop("obs_dim"), 7, **kw)
    # A stored config's plain dict is refused with a hint rather than failing mid-forward.
    with pytest.raises(TypeError, match="AirspaceConfig"):
        EdgeGraphNet(OBS_DIM, 7, {"radius_m": 1.0})


def test_net_uses_its_airspace_and_keeps_a_copy():
    """The net's edge features follow the airspace it was built with, and only that one."""
    air = AirspaceConfig(radius_m=120_000.0, c2_radius_m=8_000.0)
    net = make_net(compact=False, airspace=air, lookahead_s=200.0)
    air.radius_m = 1.0                                      # the caller's later edit is ignored
    assert net.airspace.radius_m == 120_000.0 and net.airspace.c2_radius_m == 8_000.0
    assert net.lookahead_s == 200.0
    obs, mask, *adjs = make_inputs()
    default = make_net(compact=False)                       # same seed: same weights
    assert all(torch.equal(a, b) for a, b in zip(net.state_dict().values(),
                                                 default.state_dict().values(), strict=True))
    assert not torch.allclose(net(obs, mask, *adjs), default(obs, mask, *adjs))
    x = torch.where(mask.unsqueeze(-1), obs, torch.zeros(()))
    ref = AirspaceConfig(radius_m=120_000.0, c2_radius_m=8_000.0)
    torch.testing.assert_close(net._dense_forward(obs, mask, tuple(adjs)),
                               _forward_with_edges(net, x, mask, adjs,
                                                   edge_features(x, ref, lookahead_s=200.0)))


def _forward_with_edges(net, x, mask, adjs, edge):
    """``EdgeGraphNet._dense_forward`` with the edge features given (zeroed observations)."""
    e = net.embed(x)
    h = e
    for layer, adj in zip(net.graph_layers, adjs, strict=True):
        h = h + layer(e, edge, adj, mask)
    return net.head(torch.relu(h)).masked_fill(~mask.unsqueeze(-1), 0.0)


def test_parameter_count_comparable_to_gat():
    edge = sum(p.numel() for p in EdgeGraphNet(OBS_DIM, 7).parameters())
    gat = sum(p.numel() for p in GraphNet(OBS_DIM, 7, "gat").parameters())
    assert gat < edge < 1.3 * gat


# --------------------------------------------------------------------------- selection

def test_config_and_factory_select_the_net():
    assert "edge_gat" in MODEL_LAYERS and {"gat", "gcn"} <= set(MODEL_LAYERS)
    cfg = ModelConfig(layer="edge_gat", hidden_dims=[32, 64], head_hidden_dim=16,
                      edge_att_dim=8, edge_lookahead_s=120.0)
    cfg.validate()
    torch.manual_seed(3)
    net = build_net(OBS_DIM, 7, cfg)
    assert isinstance(net, EdgeGraphNet) and net.lookahead_s == 120.0
    assert net.airspace == AirspaceConfig()
    assert net.graph_layers[0].att_dim == 8 and net.head[0].out_features == 16
    torch.manual_seed(3)
    same = EdgeGraphNet.from_config(OBS_DIM, 7, cfg)
    inputs = make_inputs()
    torch.testing.assert_close(net(*inputs), same(*inputs))
    air = AirspaceConfig(radius_m=100_000.0)
    assert build_net(OBS_DIM, 1, cfg, airspace=air).airspace == air
    for layer in ("gat", "gcn"):
        assert type(build_net(OBS_DIM, 7, ModelConfig(layer=layer))) is GraphNet
    for bad in (dict(layer="edge"), dict(layer="edge_gat", gat_heads=3),
                dict(edge_att_dim=0), dict(edge_lookahead_s=-1.0),
                dict(edge_lookahead_s=math.inf)):
        with pytest.raises(ValueError) as info:
            ModelConfig(**bad).validate()
        if "layer" in bad and bad["layer"] == "edge":
            assert "edge_gat" in str(info.value) and "gcn" in str(info.value)


#: A committed edge_gat checkpoint (cited in its results' summary).
EDGE_CHECKPOINT = (Path(__file__).resolve().parents[1] / "results" / "learned-avoidance"
                   / "screens" / "checkpoints" / "edge_gat-edge_dagger_k0_seed0.pt")


@pytest.mark.skipif(not EDGE_CHECKPOINT.is_file(), reason="committed checkpoint not present")
def test_committed_checkpoint_loads_with_its_airspace():
    """The constants are not in the state_dict: the loaded net must get the airspace the run was
    trained in (the stored ``sim.airspace``) and the stored model's lookahead."""
    from marl_atc.baselines.checkpoint import load_actor, load_checkpoint

    actor, config = load_actor(EDGE_CHECKPOINT)
    assert isinstance(actor, EdgeGraphNet)
    assert actor.airspace == AirspaceConfig(**config["sim"]["airspace"])
    assert actor.lookahead_s == config["model"]["edge_lookahead_s"]
    rebuilt = build_net(actor.obs_dim, actor.out_dim, ModelConfig(**config["model"]),
                        AirspaceConfig(**config["sim"]["airspace"]))
    rebuilt.load_state_dict(load_checkpoint(EDGE_CHECKPOINT)["actor"])
    inputs = make_inputs(obs_dim=actor.obs_dim)
    with torch.no_grad():
        out = actor(*inputs)
        torch.testing.assert_close(rebuilt.eval()(*inputs), out, atol=0, rtol=0)
    assert torch.isfinite(out).all()


def test_hydra_model_group_has_edge_gat():
    from hydra import compose, initialize_config_dir

    from marl_atc.training.config import register_configs, train_config_from_hydra

    register_configs()
    conf = Path(__file__).resolve().parents[1] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = compose("train", overrides=["run_dir=/tmp/unused", "model=edge_gat",
                                          "model.edge_att_dim=8"])
    cfg = train_config_from_hydra(cfg)
    cfg.validate()
    assert cfg.model.layer == "edge_gat" and cfg.model.edge_att_dim == 8
    assert cfg.model.edge_lookahead_s == 300.0


def test_tiny_training_run_with_edge_gat(tmp_path):
    from marl_atc.baselines.checkpoint import load_actor, load_checkpoint
    from marl_atc.training import train

    cfg = TrainConfig(run_dir=str(tmp_path))
    cfg.model = ModelConfig(layer="edge_gat")
    cfg.training = TrainingConfig(n_airspaces=2, steps_per_batch=16, max_updates=2)
    cfg.logger.progress_bar = False
    cfg.checkpoint_every = 1
    summary = train(cfg)
    assert summary["counters"]["updates"] == 2
    assert all(math.isfinite(v) for v in summary["last_metrics"].values()
               if isinstance(v, float))
    state = load_checkpoint(tmp_path / "final.pt")
    assert state["config"]["model"]["layer"] == "edge_gat"
    actor, _ = load_actor(tmp_path / "final.pt")
    assert isinstance(actor, EdgeGraphNet) and not actor.training
    obs, mask, *adjs = make_inputs(obs_dim=actor.obs_dim)
    assert torch.isfinite(actor(obs, mask, *adjs)).all()
