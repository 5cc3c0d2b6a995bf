"""Tests of ``marl_atc.models``: dense masked GAT/GCN layers and the Fig. 4 actor/critic."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from marl_atc.models import (
    GRAPH_LAYERS,
    DenseGATLayer,
    DenseGCNLayer,
    GraphLayerConfig,
    GraphNet,
    ModelConfig,
    build_graph_layer,
    make_actor_net,
    make_critic_net,
    masked_softmax,
    prepare_adjacency,
)

LAYERS = ("gat", "gcn")
OBS_DIM = 9


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def make_inputs(lead=(), m=6, obs_dim=OBS_DIM, p_present=0.7, seed=0, dtype=torch.float32):
    """Random airspace(s) honouring the data contract: symmetric, no self-loops, masked."""
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(*lead, m, obs_dim, generator=g, dtype=dtype)
    mask = torch.rand(*lead, m, generator=g) < p_present
    keep = mask.unsqueeze(-1) & mask.unsqueeze(-2) & ~torch.eye(m, dtype=torch.bool)
    adjs = []
    for p in (0.8, 0.5, 0.25):  # A_all denser than A_C1 denser than A_C2, like the volumes
        a = torch.rand(*lead, m, m, generator=g) < p
        a = (a | a.transpose(-1, -2)) & keep
        adjs.append(a)
    return obs, mask, *adjs


def make_net(layer, out_dim=7, seed=0, **kw):
    torch.manual_seed(seed)
    net = GraphNet(OBS_DIM, out_dim, layer=layer, **kw)
    # Non-zero biases so that the "absent rows are exactly 0" checks are not trivially met.
    with torch.no_grad():
        for mod in net.graph_layers:
            mod.bias.normal_(0.0, 0.5)
    return net


def permute(inputs, perm):
    obs, mask, *adjs = inputs
    adjs = [a[..., perm, :][..., :, perm] for a in adjs]
    return obs[..., perm, :], mask[..., perm], *adjs


def all_grads_finite(net):
    return all(p.grad is None or bool(torch.isfinite(p.grad).all()) for p in net.parameters())


# --------------------------------------------------------------------------- API and config


def test_registry_and_factories():
    assert set(GRAPH_LAYERS) == {"gat", "gcn"}
    assert GRAPH_LAYERS["gat"] is DenseGATLayer and GRAPH_LAYERS["gcn"] is DenseGCNLayer
    for layer in LAYERS:
        actor = make_actor_net(OBS_DIM, layer=layer)
        critic = make_critic_net(OBS_DIM, layer=layer)
        assert isinstance(actor, GraphNet) and isinstance(critic, GraphNet)
        assert actor.out_dim == 7 and critic.out_dim == 1
        assert all(isinstance(m, GRAPH_LAYERS[layer]) for m in actor.graph_layers)
        assert len(actor.graph_layers) == 3
        inputs = make_inputs(lead=(2,))
        assert actor(*inputs).shape == (2, 6, 7)
        assert critic(*inputs).shape == (2, 6, 1)
    assert make_actor_net(OBS_DIM, n_actions=5)(*make_inputs()).shape == (6, 5)


def test_three_graph_layers_have_separate_weights():
    net = make_actor_net(OBS_DIM)
    ptrs = {m.lin.weight.data_ptr() for m in net.graph_layers}
    assert len(ptrs) == 3


@pytest.mark.parametrize("bad", ["gin", "GAT", ""])
def test_unknown_layer_raises_with_name(bad):
    for build in (lambda: GraphNet(OBS_DIM, 7, layer=bad),
                  lambda: make_actor_net(OBS_DIM, layer=bad),
                  lambda: make_critic_net(OBS_DIM, layer=bad),
                  lambda: build_graph_layer(bad, 8, 8),
                  lambda: ModelConfig(layer=bad).validate()):
        with pytest.raises(ValueError) as info:
            build()
        msg = str(info.value)
        assert repr(bad) in msg and "gat" in msg and "gcn" in msg


def test_config_defaults_and_validation():
    cfg = ModelConfig()
    cfg.validate()
    assert GraphLayerConfig is ModelConfig
    assert cfg.layer == "gat" and cfg.hidden_dims == [64, 128] and cfg.head_hidden_dim == 64
    assert cfg.gat_heads == 4 and cfg.gat_negative_slope == 0.2
    fields = {f.name: f for f in dataclasses.fields(ModelConfig)}
    assert fields["hidden_dims"].type in ("list[int]", list[int])
    assert ModelConfig().hidden_dims is not ModelConfig().hidden_dims  # default_factory
    for bad in (dict(hidden_dims=[]), dict(hidden_dims=[64, 0]), dict(hidden_dims=[64, -1]),
                dict(head_hidden_dim=0), dict(gat_heads=0), dict(gat_heads=3),
                dict(gat_negative_slope=-0.1), dict(gat_negative_slope=math.nan),
                dict(layer="nope")):
        with pytest.raises(ValueError):
            ModelConfig(**bad).validate()
    # Heads only constrain GAT.
    ModelConfig(layer="gcn", gat_heads=3).validate()
    with pytest.raises(ValueError):
        GraphNet(OBS_DIM, 7, gat_heads=3)
    with pytest.raises(ValueError):
        GraphNet(0, 7)


def test_from_config_matches_kwargs():
    cfg = ModelConfig(layer="gcn", hidden_dims=[32, 64], head_hidden_dim=16)
    torch.manual_seed(1)
    a = GraphNet.from_config(OBS_DIM, 7, cfg)
    torch.manual_seed(1)
    b = make_actor_net(OBS_DIM, **cfg.net_kwargs())
    inputs = make_inputs()
    torch.testing.assert_close(a(*inputs), b(*inputs))
    assert a.graph_layers[0].out_dim == 64 and a.head[0].out_features == 16


def test_shape_errors():
    net = make_actor_net(OBS_DIM)
    obs, mask, a1, a2, a3 = make_inputs(lead=(2,))
    with pytest.raises(ValueError):
        net(obs[..., :4], mask, a1, a2, a3)
    with pytest.raises(ValueError):
        net(obs, mask[..., :4], a1, a2, a3)
    with pytest.raises(ValueError):
        net(obs, mask, a1[..., :4], a2, a3)


# --------------------------------------------------------------------------- model invariances


@pytest.mark.parametrize("layer", LAYERS)
def test_permutation_equivariance(layer):
    net = make_net(layer)
    inputs = make_inputs(lead=(3,), m=8)
    out = net(*inputs)
    for seed in range(3):
        perm = torch.randperm(8, generator=torch.Generator().manual_seed(seed))
        out_p = net(*permute(inputs, perm))
        torch.testing.assert_close(out_p, out[..., perm, :], atol=1e-5, rtol=0)


@pytest.mark.parametrize("layer", LAYERS)
def test_padding_invariance(layer):
    net = make_net(layer)
    obs, mask, *adjs = make_inputs(lead=(2,), m=5, p_present=0.8)
    out = net(obs, mask, *adjs)
    # Insert 4 absent slots at scattered positions, holding garbage (huge, inf, NaN).
    m_new = 9
    g = torch.Generator().manual_seed(3)
    slots = torch.sort(torch.randperm(m_new, generator=g)[:5]).values
    obs_p = torch.randn(2, m_new, OBS_DIM, generator=g) * 1e6
    obs_p[:, :, 0] = torch.tensor([math.nan, math.inf, -math.inf, 1.0] * 2 + [math.nan])
    obs_p[:, slots] = obs
    mask_p = torch.zeros(2, m_new, dtype=torch.bool)
    mask_p[:, slots] = mask
    adjs_p = []
    for a in adjs:
        ap = torch.zeros(2, m_new, m_new, dtype=torch.bool)
        ap[:, slots.unsqueeze(-1), slots] = a
        adjs_p.append(ap)
    out_p = net(obs_p, mask_p, *adjs_p)
    assert torch.isfinite(out_p).all()
    torch.testing.assert_close(out_p[:, slots], out, atol=1e-5, rtol=0)
    pad = torch.ones(m_new, dtype=torch.bool)
    pad[slots] = False
    assert (out_p[:, pad] == 0).all()


def _spread_inputs(s=48, m=40, seed=7):
    """``s`` airspaces of ``m`` slots whose present counts spread over 0..m (some empty)."""
    obs, _, *adjs = make_inputs(lead=(s,), m=m, p_present=1.1, seed=seed)
    g = torch.Generator().manual_seed(seed)
    counts = torch.randint(0, m + 1, (s,), generator=g)
    counts[:3] = torch.tensor([0, 1, m])
    mask = torch.rand(s, m, generator=g).argsort(-1) < counts.unsqueeze(-1)
    keep = mask.unsqueeze(-1) & mask.unsqueeze(-2)
    return obs, mask, *(a & keep for a in adjs)


def test_slot_groups_cover_every_sample_with_aircraft_once():
    from marl_atc.models.compact import MAX_CALL_SLOTS, slot_groups

    counts = np.array([0, 3, 3, 40, 7, 0, 12, 39, 1] * 300)
    groups = slot_groups(counts)
    assert len(groups) > 1
    seen = np.concatenate([samples for samples, _ in groups])
    assert sorted(seen.tolist()) == np.flatnonzero(counts).tolist()
    for samples, n in groups:
        assert n == counts[samples].max() and samples.size * n <= MAX_CALL_SLOTS
    assert slot_groups(np.zeros(5, int)) == []
    assert [(g.tolist(), n) for g, n in slot_groups(np.array([2, 2, 0]))] == [([0, 1], 2)]


@pytest.mark.parametrize("layer", LAYERS)
def test_compacted_groups_equal_the_padded_forward(layer):
    """``compacted`` runs samples of similar present counts together: every call gets some
    samples' present aircraft in slot order with the sub-adjacency among them (checked against
    plain indexing, bit for bit), and outputs and gradients equal the padded forward."""
    from marl_atc.models.compact import compacted

    obs, mask, *adjs = _spread_inputs()
    calls = []
    real = make_net(layer)

    def forward(o, m, a):
        calls.append((o, m, a))
        return real._dense_forward(o, m, a)

    out = compacted(forward, obs, mask, tuple(adjs), 7)
    assert len(calls) > 1
    ref_net = make_net(layer, compact=False)
    torch.testing.assert_close(out, ref_net(obs, mask, *adjs), atol=1e-5, rtol=1e-5)
    for o, m_c, a_c in calls:
        for s_c in range(o.shape[0]):
            # the sample this row came from: the one with these present observations
            s = next(k for k in range(obs.shape[0]) if int(mask[k].sum()) == int(m_c[s_c].sum())
                     and torch.equal(obs[k][mask[k]], o[s_c][m_c[s_c]]))
            slots = mask[s].nonzero()[:, 0]
            n_p = slots.numel()
            assert bool(m_c[s_c, :n_p].all()) and not m_c[s_c, n_p:].any()
            for a_g, a in zip(a_c, adjs, strict=True):
                assert torch.equal(a_g[s_c, :n_p, :n_p], a[s][slots][:, slots])
    out.square().sum().backward()
    ref_net(obs, mask, *adjs).square().sum().backward()
    for p, q in zip(real.parameters(), ref_net.parameters(), strict=True):
        torch.testing.assert_close(p.grad, q.grad, atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize("layer", LAYERS)
def test_absent_aircraft_have_no_influence(layer):
    net = make_net(layer)
    obs, mask, *adjs = make_inputs(lead=(4,), m=7, p_present=0.6, seed=5)
    assert (~mask).any() and mask.any()
    out = net(obs, mask, *adjs)
    assert (out[~mask] == 0).all()
    # Garbage observations for absent slots and adjacency that wrongly links them to everyone:
    # the model must mask by itself.
    obs2 = obs.clone()
    obs2[~mask] = torch.randn(int((~mask).sum()), OBS_DIM) * 1e3
    obs2[~mask, 1] = math.nan
    absent_pair = ~mask.unsqueeze(-1) | ~mask.unsqueeze(-2)
    adjs2 = [a | absent_pair for a in adjs]
    obs2.requires_grad_(True)
    out2 = net(obs2, mask, *adjs2)
    torch.testing.assert_close(out2, out, atol=1e-6, rtol=0)
    assert (out2[~mask] == 0).all()
    out2.sum().backward()
    assert torch.isfinite(obs2.grad).all()
    assert (obs2.grad[~mask] == 0).all()
    assert all_grads_finite(net)


@pytest.mark.parametrize("layer", LAYERS)
def test_forward_is_fig4_composition(layer):
    """out = head(ReLU(e + g(e, A_all) + g'(e, A_C1) + g''(e, A_C2))), e = embed(obs), masked."""
    net = make_net(layer)
    obs, mask, a_all, a_c1, a_c2 = make_inputs(lead=(2,), m=7, seed=2)
    e = net.embed(torch.where(mask.unsqueeze(-1), obs, 0.0))
    g = [mod(e, a, mask) for mod, a in zip(net.graph_layers, (a_all, a_c1, a_c2), strict=True)]
    expected = net.head(torch.relu(e + g[0] + g[1] + g[2])) * mask.unsqueeze(-1)
    torch.testing.assert_close(net(obs, mask, a_all, a_c1, a_c2), expected)
    # Each adjacency feeds its own layer: swapping two of them changes the result.
    assert not torch.allclose(net(obs, mask, a_all, a_c2, a_c1), expected)


@pytest.mark.parametrize("layer", LAYERS)
def test_neighbours_matter(layer):
    """Sanity check that the graph layers actually pass messages between present aircraft."""
    net = make_net(layer)
    obs, mask, *adjs = make_inputs(m=4, p_present=1.1)
    adjs = [torch.ones(4, 4, dtype=torch.bool) & ~torch.eye(4, dtype=torch.bool)] * 3
    out = net(obs, mask, *adjs)
    obs2 = obs.clone()
    obs2[3] += 1.0
    out2 = net(obs2, mask, *adjs)
    assert (out2[:3] - out[:3]).abs().max() > 1e-4
    # Without edges, aircraft 3 cannot influence the others.
    empty = [torch.zeros(4, 4, dtype=torch.bool)] * 3
    torch.testing.assert_close(net(obs, mask, *empty)[:3], net(obs2, mask, *empty)[:3])


@pytest.mark.parametrize("layer", LAYERS)
@pytest.mark.parametrize("case", ["empty_adjacency", "all_absent", "single_present", "no_slots"])
def test_no_nan_in_degenerate_cases(layer, case):
    net = make_net(layer)
    m = 0 if case == "no_slots" else 5
    obs, mask, *adjs = make_inputs(lead=(3,), m=m, p_present=0.8)
    if case == "empty_adjacency":
        adjs = [torch.zeros_like(a) for a in adjs]
    elif case == "all_absent":
        mask = torch.zeros_like(mask)
        adjs = [torch.zeros_like(a) for a in adjs]
    elif case == "single_present":
        mask = torch.zeros_like(mask)
        mask[:, 2] = True
        adjs = [torch.zeros_like(a) for a in adjs]
    obs.requires_grad_(True)
    out = net(obs, mask, *adjs)
    assert out.shape == (3, m, 7)
    assert torch.isfinite(out).all()
    assert (out[~mask] == 0).all()
    (out.square().sum() + out.sum()).backward()
    assert all_grads_finite(net)
    assert torch.isfinite(obs.grad).all()
    if case == "empty_adjacency":
        # With no edges every aircraft only sees itself: the result equals a one-slot airspace.
        one = net(obs[:, 1:2].detach(), mask[:, 1:2], *(a[:, 1:2, 1:2] for a in adjs))
        torch.testing.assert_close(out[:, 1:2], one, atol=1e-6, rtol=0)


@pytest.mark.parametrize("layer", LAYERS)
def test_batch_shapes_match_one_at_a_time(layer):
    net = make_net(layer)
    t, b, m = 3, 2, 6
    inputs = make_inputs(lead=(t, b), m=m)
    out_tb = net(*inputs)
    assert out_tb.shape == (t, b, m, 7)
    out_b = torch.stack([net(*(x[i] for x in inputs)) for i in range(t)])
    out_0 = torch.stack([torch.stack([net(*(x[i, j] for x in inputs)) for j in range(b)])
                         for i in range(t)])
    flat = net(*(x.flatten(0, 1) for x in inputs)).unflatten(0, (t, b))
    for other in (out_b, out_0, flat):
        torch.testing.assert_close(other, out_tb, atol=1e-5, rtol=0)


@pytest.mark.parametrize("layer", LAYERS)
def test_float_masks_and_adjacency_are_accepted(layer):
    net = make_net(layer)
    obs, mask, *adjs = make_inputs(lead=(2,))
    out = net(obs, mask, *adjs)
    out_f = net(obs, mask.float(), *(a.float() for a in adjs))
    torch.testing.assert_close(out_f, out)


@pytest.mark.parametrize("layer", LAYERS)
def test_vmap(layer):
    net = make_net(layer, out_dim=1)
    inputs = make_inputs(lead=(4, 3), m=6)
    expected = net(*inputs)
    got = torch.vmap(net, randomness="error")(*inputs)
    torch.testing.assert_close(got, expected, atol=1e-5, rtol=0)
    # vmap over a non-leading dim (GAE vmaps over whichever dim it is given).
    got1 = torch.vmap(net, in_dims=1, out_dims=1)(*inputs)
    torch.testing.assert_close(got1, expected, atol=1e-5, rtol=0)
    # Nested vmap down to a single airspace, and gradients through vmap.
    got2 = torch.vmap(torch.vmap(net))(*inputs)
    torch.testing.assert_close(got2, expected, atol=1e-5, rtol=0)
    torch.vmap(net)(*inputs).sum().backward()
    assert all_grads_finite(net)


@pytest.mark.parametrize("layer", LAYERS)
def test_vmap_with_functional_params(layer):
    """The pattern TorchRL uses: vmap over stacked parameter copies and data."""
    net = make_net(layer, out_dim=1)
    params = {k: torch.stack([v, v + 0.01]) for k, v in net.named_parameters()}
    inputs = make_inputs(lead=(2, 3), m=5)

    def call(p, *x):
        return torch.func.functional_call(net, p, x)

    got = torch.vmap(call)(params, *inputs)
    for i in range(2):
        p_i = {k: v[i] for k, v in params.items()}
        torch.testing.assert_close(got[i], call(p_i, *(x[i] for x in inputs)), atol=1e-5,
                                   rtol=0)


# --------------------------------------------------------------------------- layer references


def hand_graph():
    """6 slots, slot 4 absent; undirected edges 0-1, 0-2, 1-2, 2-3, 3-4 (absent); 5 isolated."""
    m = 6
    mask = torch.tensor([True, True, True, True, False, True])
    adj = torch.zeros(m, m, dtype=torch.bool)
    for i, j in [(0, 1), (0, 2), (1, 2), (2, 3), (3, 4)]:
        adj[i, j] = adj[j, i] = True
    x = torch.randn(m, 8, generator=torch.Generator().manual_seed(7), dtype=torch.float64)
    return x, adj, mask


def neighbours(adj, mask, i):
    """Present neighbours of present node i plus the self-loop, by plain Python."""
    return [j for j in range(adj.shape[0]) if mask[j] and (j == i or bool(adj[i, j]))]


def test_gcn_matches_loop_reference():
    x, adj, mask = hand_graph()
    layer = DenseGCNLayer(8, 5).double()
    with torch.no_grad():
        layer.bias.normal_()
    out = layer(x, adj, mask)
    w, b = layer.lin.weight, layer.bias
    for i in range(x.shape[0]):
        if not mask[i]:
            assert (out[i] == 0).all()
            continue
        d_i = len(neighbours(adj, mask, i))
        acc = torch.zeros(5, dtype=torch.float64)
        for j in neighbours(adj, mask, i):
            d_j = len(neighbours(adj, mask, j))
            acc = acc + (w @ x[j]) / math.sqrt(d_i * d_j)
        torch.testing.assert_close(out[i], acc + b)
    # Node 3's edge to the absent node 4 must not count towards its degree.
    assert len(neighbours(adj, mask, 3)) == 2


@pytest.mark.parametrize("heads", [1, 2, 4])
def test_gat_matches_loop_reference(heads):
    x, adj, mask = hand_graph()
    torch.manual_seed(heads)
    layer = DenseGATLayer(8, 4 * heads, heads=heads, negative_slope=0.2).double()
    with torch.no_grad():
        layer.bias.normal_()
    out = layer(x, adj, mask).detach()
    layer.requires_grad_(False)
    c = layer.head_width
    wx = [(layer.lin.weight @ x[j]).view(heads, c) for j in range(x.shape[0])]
    for i in range(x.shape[0]):
        if not mask[i]:
            assert (out[i] == 0).all()
            continue
        nbrs = neighbours(adj, mask, i)
        parts = []
        for h in range(heads):
            logits = []
            for j in nbrs:
                e = float(layer.att_dst[h] @ wx[i][h] + layer.att_src[h] @ wx[j][h])
                logits.append(e if e > 0 else 0.2 * e)
            z = max(logits)
            weights = [math.exp(e - z) for e in logits]
            total = sum(weights)
            parts.append(sum(wt / total * wx[j][h] for wt, j in zip(weights, nbrs, strict=True)))
        torch.testing.assert_close(out[i], torch.cat(parts) + layer.bias)


@pytest.mark.parametrize("layer", LAYERS)
def test_layer_accepts_any_leading_dims(layer):
    mod = build_graph_layer(layer, 8, 8, gat_heads=2)
    x = torch.randn(2, 3, 5, 8)
    mask = torch.rand(2, 3, 5) < 0.7
    adj = torch.rand(2, 3, 5, 5) < 0.5
    out = mod(x, adj, mask)
    assert out.shape == (2, 3, 5, 8)
    torch.testing.assert_close(out[1, 2], mod(x[1, 2], adj[1, 2], mask[1, 2]), atol=1e-6,
                               rtol=0)


def test_prepare_adjacency():
    mask = torch.tensor([True, False, True])
    adj = torch.ones(3, 3, dtype=torch.bool)
    got = prepare_adjacency(adj, mask)
    expected = torch.tensor([[1, 0, 1], [0, 1, 0], [1, 0, 1]], dtype=torch.bool)
    assert torch.equal(got, expected)


def test_masked_softmax_is_safe():
    scores = torch.randn(2, 4, requires_grad=True)
    allowed = torch.tensor([[True, False, True, False], [False, False, False, False]])
    p = masked_softmax(scores, allowed)
    assert torch.isfinite(p).all()
    torch.testing.assert_close(p[0, [0, 2]], torch.softmax(scores[0, [0, 2]], -1))
    assert (p[0, [1, 3]] == 0).all() and (p[1] == 0).all()
    (p * torch.randn(2, 4)).sum().backward()
    assert torch.isfinite(scores.grad).all() and (scores.grad[1] == 0).all()
