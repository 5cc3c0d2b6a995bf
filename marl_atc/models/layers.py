"""Dense, masked graph layers (GCN, GAT) over padded aircraft slots (docs/model.md §6).

Every layer maps node features ``x [..., M, F_in]`` with a boolean adjacency ``adj [..., M, M]``
and a presence mask ``mask [..., M]`` to ``[..., M, F_out]``.  Leading dims ``...`` may be
anything, including none: all operations broadcast over them, so nothing is flattened and the
layers run unchanged under ``torch.vmap`` (TorchRL's GAE vmaps the critic).

Documented choices:

* **Self-loops.**  The data has none; the layers add one on every slot's diagonal.  A present
  aircraft with an empty adjacency row therefore still aggregates itself (finite output, no
  softmax over an empty set, no zero degree).  Absent slots get a self-loop too, but only so that
  their (discarded) rows stay finite: their output is set to exactly 0.
* **Masking is the layer's own job.**  The adjacency is ANDed with ``mask`` on rows and columns, so
  an absent slot can never send or receive a message even if the adjacency claims otherwise.
  Features of absent slots must be finite (a zero weight times NaN is still NaN in a matmul);
  ``GraphNet`` guarantees this by zeroing padded observations before the first layer.
* **GCN normalisation** is the symmetric ``D^-1/2 (A + I) D^-1/2 X W + b`` (Kipf & Welling), with
  degrees counted over present neighbours plus the self-loop.
* **GAT** follows Veličković et al.: ``heads`` attention heads of width ``out_dim // heads``
  concatenated to ``out_dim`` (default 4 x 32 = 128), LeakyReLU slope 0.2, softmax over present
  neighbours plus self.

Own implementation vs. ``torch_geometric.nn.dense`` (``benchmarks/bench_layers.py``): x
``[64, 20, 128]`` (requires grad), 3 of 4 slots present, forward + backward per call, CPU, torch
2.13, 1 intra-op thread, median CPU time of 3 runs on a shared 2-core machine (wall time was
noisier; the two-thread numbers on an idle machine ranked the same way):

=====  ========  ==============  ======================================================
layer  own (ms)  PyG dense (ms)  notes
=====  ========  ==============  ======================================================
GCN    2.8       2.9             equal within noise; outputs identical (max diff 0)
GAT    6.4       9.6             own ~1/3 cheaper; max diff 2e-6 (float32)
=====  ========  ==============  ======================================================

PyG gets a pre-masked float adjacency and flattened ``[B, N, F]`` input in the comparison; both
run under ``torch.vmap``.  The own layers are used: as fast or faster, any number of leading dims
without the flatten/unflatten PyG's ``[B, N, F]`` contract needs, they mask columns themselves
(PyG only multiplies output rows by ``mask``), and their softmax is NaN-safe by construction.
The GAT speed comes from folding the attention vectors into the projection matmul and from
keeping the ``[..., H, M, M]`` score tensor in standard layout (a head-last layout made the
LeakyReLU backward ~8x slower).  For scale, the whole actor ``GraphNet`` on obs ``[64, 20, 9]``:
GCN ~13 ms, GAT ~24 ms forward + backward under the same conditions.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch._C._functorch import is_batchedtensor

__all__ = [
    "GRAPH_LAYERS",
    "DenseGATLayer",
    "DenseGCNLayer",
    "FusedShape",
    "build_graph_layer",
    "fused_layers_forward",
    "grouped_linear",
    "check_layer_name",
    "masked_softmax",
    "parallel_graph_layers",
    "prepare_adjacency",
]


def _as_bool(t: Tensor) -> Tensor:
    # Accept 0/1 float or integer masks from callers that did not keep the bool dtype.
    return t if t.dtype == torch.bool else t != 0


def prepare_adjacency(adj: Tensor, mask: Tensor) -> Tensor:
    """Restrict ``adj`` to present pairs and add a self-loop on every slot.

    Args:
        adj: ``[..., M, M]`` adjacency (bool or 0/1), ``adj[..., i, j]`` = ``j`` sends to ``i``.
        mask: ``[..., M]`` bool, slot holds a present aircraft.

    Returns:
        ``[..., M, M]`` bool: ``adj & mask_i & mask_j`` with the diagonal set to True.
    """
    mask = _as_bool(mask)
    m = adj.shape[-1]
    allowed = _as_bool(adj) & mask.unsqueeze(-1) & mask.unsqueeze(-2)
    eye = torch.eye(m, dtype=torch.bool, device=adj.device)
    return allowed | eye


def masked_softmax(scores: Tensor, allowed: Tensor, dim: int = -1) -> Tensor:
    """Softmax of ``scores`` over the ``allowed`` entries along ``dim``; 0 elsewhere.

    A slice with no allowed entry yields all zeros with zero (not NaN) gradients: a plain
    ``-inf`` fill would give ``softmax(all -inf) = NaN`` and NaN gradients through ``where``.

    Args:
        scores: float tensor, e.g. ``[..., H, M, M]``.
        allowed: bool tensor broadcastable to ``scores``.
        dim: dimension to normalise over.
    """
    any_allowed = allowed.any(dim=dim, keepdim=True)
    # The -inf bias is built on ``allowed`` (often a broadcast [..., 1, M, M] mask, smaller than
    # ``scores``); exp(-inf) is exactly 0, so masked entries need no second fill.
    bias = torch.zeros_like(allowed, dtype=scores.dtype).masked_fill(~allowed, float("-inf"))
    # Rows with nothing allowed get a finite dummy bias; their probabilities are zeroed below.
    bias = bias.masked_fill(~any_allowed, 0.0)
    probs = torch.softmax(scores + bias, dim=dim)
    return probs * any_allowed.to(scores.dtype)


class DenseGCNLayer(nn.Module):
    """Dense masked graph convolution ``D^-1/2 (A + I) D^-1/2 X W + b``.

    Args:
        in_dim: input feature width ``F_in``.
        out_dim: output feature width ``F_out``.
        bias: add a learnable bias after aggregation.
    """

    def __init__(self, in_dim: int, out_dim: int, bias: bool = True) -> None:
        super().__init__()
        self.in_dim = in_dim
        self.out_dim = out_dim
        self.lin = nn.Linear(in_dim, out_dim, bias=False)
        self.bias = nn.Parameter(torch.zeros(out_dim)) if bias else None
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Glorot weights and zero bias, as in Kipf & Welling and PyG."""
        nn.init.xavier_uniform_(self.lin.weight)
        if self.bias is not None:
            nn.init.zeros_(self.bias)

    def forward(self, x: Tensor, adj: Tensor, mask: Tensor) -> Tensor:
        """Aggregate ``x [..., M, F_in]`` over ``adj [..., M, M]``; returns ``[..., M, F_out]``.

        Rows of absent slots (``mask [..., M]`` False) are exactly 0.
        """
        mask = _as_bool(mask)
        a = prepare_adjacency(adj, mask).to(x.dtype)
        # Degree >= 1 thanks to the self-loop, so rsqrt never sees 0.
        d_inv_sqrt = a.sum(dim=-1).rsqrt()  # [..., M]
        # Normalise the matrix, not the features: it needs no gradient and M < F here.
        a = d_inv_sqrt.unsqueeze(-1) * a * d_inv_sqrt.unsqueeze(-2)
        out = torch.matmul(a, self.lin(x))
        if self.bias is not None:
            out = out + self.bias
        # A multiply is markedly cheaper than masked_fill (forward and backward) on CPU; it is
        # exact here because absent rows are finite (see the module notes).
        return out * mask.unsqueeze(-1).to(out.dtype)

    def extra_repr(self) -> str:
        return f"{self.in_dim}, {self.out_dim}, bias={self.bias is not None}"


class DenseGATLayer(nn.Module):
    """Dense masked multi-head graph attention (Veličković et al., 2018), heads concatenated.

    ``e_ij = LeakyReLU(a_dst . W x_i + a_src . W x_j)`` per head, softmax over present
    neighbours ``j`` of ``i`` plus ``i`` itself, ``out_i = concat_h sum_j alpha_ij W x_j + b``.

    Args:
        in_dim: input feature width ``F_in``.
        out_dim: output width ``F_out`` = ``heads * head width``; must be divisible by ``heads``.
        heads: number of attention heads.
        negative_slope: LeakyReLU slope of the attention logits.
        bias: add a learnable bias after aggregation.
    """

    def __init__(self, in_dim: int, out_dim: int, heads: int = 4, negative_slope: float = 0.2,
                 bias: bool = True) -> None:
        super().__init__()
        if heads <= 0 or out_dim % heads != 0:
            raise ValueError(f"GAT out_dim={out_dim} must be divisible by heads={heads} (> 0)")
        self.in_dim = in_dim
        self.out_dim = out_dim
        self.heads = heads
        self.head_width = out_dim // heads
        self.negative_slope = negative_slope
        self.lin = nn.Linear(in_dim, out_dim, bias=False)
        self.att_src = nn.Parameter(torch.empty(heads, self.head_width))
        self.att_dst = nn.Parameter(torch.empty(heads, self.head_width))
        self.bias = nn.Parameter(torch.zeros(out_dim)) if bias else None
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Glorot weights and attention vectors, zero bias, as in the GAT paper and PyG."""
        nn.init.xavier_uniform_(self.lin.weight)
        # Same bound as PyG's glorot on its [1, 1, H, C] attention tensors: sqrt(6 / (H + C)).
        bound = (6.0 / (self.heads + self.head_width)) ** 0.5
        nn.init.uniform_(self.att_src, -bound, bound)
        nn.init.uniform_(self.att_dst, -bound, bound)
        if self.bias is not None:
            nn.init.zeros_(self.bias)

    def forward(self, x: Tensor, adj: Tensor, mask: Tensor) -> Tensor:
        """Attend over ``adj [..., M, M]`` with features ``x [..., M, F_in]``.

        Returns ``[..., M, F_out]``; rows of absent slots (``mask [..., M]`` False) are exactly 0.
        """
        mask = _as_bool(mask)
        heads, width = self.heads, self.head_width
        allowed = prepare_adjacency(adj, mask).unsqueeze(-3)  # [..., 1, M, M]
        # a . (W x) = (a^T W) x: fold both attention vectors into the projection so one matmul
        # yields features and per-head scores (faster than mul + sum over [..., M, H, C]).
        w = self.lin.weight.view(heads, width, self.in_dim)
        w_src = torch.einsum("hc,hci->hi", self.att_src, w)  # [H, F_in]
        w_dst = torch.einsum("hc,hci->hi", self.att_dst, w)  # [H, F_in]
        z = F.linear(x, torch.cat([self.lin.weight, w_src, w_dst], dim=0))
        h, score_src, score_dst = z.split([self.out_dim, heads, heads], dim=-1)
        h = h.unflatten(-1, (heads, width)).transpose(-3, -2)  # [..., H, M, C]
        # contiguous: otherwise the broadcast sum inherits a head-last memory layout, and the
        # later elementwise backward passes (LeakyReLU above all) fall off the fast path.
        score_src = score_src.transpose(-1, -2).contiguous()  # [..., H, M]
        score_dst = score_dst.transpose(-1, -2).contiguous()  # [..., H, M]
        # [..., H, M_i, M_j]: target i's score + source j's score.
        scores = score_dst.unsqueeze(-1) + score_src.unsqueeze(-2)
        scores = F.leaky_relu(scores, self.negative_slope)
        alpha = masked_softmax(scores, allowed, dim=-1)
        out = torch.matmul(alpha, h).transpose(-3, -2).flatten(-2)  # [..., M, H*C]
        if self.bias is not None:
            out = out + self.bias
        # A multiply is markedly cheaper than masked_fill (forward and backward) on CPU; it is
        # exact here because absent rows are finite (see the module notes).
        return out * mask.unsqueeze(-1).to(out.dtype)

    def extra_repr(self) -> str:
        return (f"{self.in_dim}, {self.out_dim}, heads={self.heads}, "
                f"negative_slope={self.negative_slope}, bias={self.bias is not None}")


GRAPH_LAYERS: dict[str, type[nn.Module]] = {
    "gat": DenseGATLayer,
    "gcn": DenseGCNLayer,
}


def check_layer_name(name: str) -> None:
    """Raise ``ValueError`` naming ``name`` and the valid choices if it is not registered."""
    if name not in GRAPH_LAYERS:
        raise ValueError(f"unknown graph layer {name!r}; valid layers: {sorted(GRAPH_LAYERS)}")


def build_graph_layer(name: str, in_dim: int, out_dim: int, *, gat_heads: int = 4,
                      gat_negative_slope: float = 0.2) -> nn.Module:
    """Instantiate the registered layer ``name`` (``"gat"`` or ``"gcn"``).

    GAT-only options are ignored for other layers.  Raises ``ValueError`` for an unknown name.
    """
    check_layer_name(name)
    cls = GRAPH_LAYERS[name]
    if cls is DenseGATLayer:
        return cls(in_dim, out_dim, heads=gat_heads, negative_slope=gat_negative_slope)
    return cls(in_dim, out_dim)


def _stacked_weight(layers: nn.ModuleList) -> Tensor:
    if isinstance(layers[0], DenseGCNLayer):
        return torch.cat([layer.lin.weight for layer in layers], dim=0)
    # Per GAT layer: [W; a_src^T W; a_dst^T W] as in DenseGATLayer.forward, all K stacked.
    weights = []
    for layer in layers:
        w = layer.lin.weight.view(layer.heads, layer.head_width, layer.in_dim)
        weights += [layer.lin.weight, torch.einsum("hc,hci->hi", layer.att_src, w),
                    torch.einsum("hc,hci->hi", layer.att_dst, w)]
    return torch.cat(weights, dim=0)


def _fused_weight(layers: nn.ModuleList) -> Tensor:
    """The layers' stacked projection weight; cached while no gradient is recorded.

    Building it is a dozen small ops, a fifth of a forward pass at inference batch sizes.
    The cache is keyed on the parameters' in-place version counters, which every optimiser
    step and ``load_state_dict`` bump, so it can never serve stale weights.
    """
    params = [p for layer in layers for p in (layer.lin.weight, getattr(layer, "att_src", None),
                                               getattr(layer, "att_dst", None)) if p is not None]
    if torch.is_grad_enabled() or any(is_batchedtensor(p) for p in params):
        return _stacked_weight(layers)
    key = tuple((id(p), p._version) for p in params)
    cached = getattr(layers, "_fused_weight_cache", None)
    if cached is None or cached[0] != key:
        with torch.inference_mode(False), torch.no_grad():
            cached = (key, _stacked_weight(layers))
        layers._fused_weight_cache = cached
    return cached[1]


@dataclass(frozen=True)
class FusedShape:
    """What a fused pass needs to know of its ``k`` layers besides the weights."""

    kind: str                 # "gat" or "gcn"
    k: int
    out_dim: int
    heads: int = 1
    negative_slope: float = 0.2


def fused_shape(layers: nn.ModuleList) -> FusedShape:
    """Check that ``layers`` can run fused and describe them (``ValueError`` otherwise)."""
    first = layers[0]
    if any(type(layer) is not type(first) for layer in layers):
        raise ValueError("parallel_graph_layers: all layers must be of one type")
    if isinstance(first, DenseGCNLayer):
        return FusedShape("gcn", len(layers), first.out_dim)
    if isinstance(first, DenseGATLayer):
        if any(layer.heads != first.heads or layer.negative_slope != first.negative_slope
               for layer in layers):
            raise ValueError("parallel_graph_layers: GAT layers differ in heads or slope")
        return FusedShape("gat", len(layers), first.out_dim, first.heads, first.negative_slope)
    raise TypeError(f"parallel_graph_layers: unsupported layer {type(first).__name__}")


def fused_bias(layers: nn.ModuleList) -> Tensor | None:
    """Sum of the layers' output biases (they add up in the net's sum)."""
    biases = [layer.bias for layer in layers if layer.bias is not None]
    return torch.stack(biases).sum(dim=0) if biases else None


def grouped_linear(x: Tensor, weight: Tensor, bias: Tensor | None = None) -> Tensor:
    """``F.linear`` that also takes one weight per group: ``weight [G, out, in]`` with
    ``x [G, ..., in]`` (and ``bias [G, out]``) is one batched matmul over the G groups."""
    if weight.ndim == 2:
        return F.linear(x, weight, bias)
    g, lead = x.shape[0], x.shape[1:-1]
    out = torch.bmm(x.reshape(g, -1, x.shape[-1]), weight.transpose(1, 2))
    if bias is not None:
        out = out + bias.unsqueeze(1)
    return out.reshape(g, *lead, weight.shape[1])


def fused_layers_forward(shape: FusedShape, weight: Tensor, bias: Tensor | None, x: Tensor,
                         adjs: tuple[Tensor, ...], mask: Tensor) -> Tensor:
    """The fused pass of :func:`parallel_graph_layers` on explicit weights.

    ``weight`` is ``_stacked_weight``'s ``[K·rows, F_in]``, or ``[G, K·rows, F_in]`` with a
    leading group axis on ``x`` (``[G, ..., M, F_in]``) for G nets of one architecture run
    side by side (``bias`` then ``[G, F_out]``).
    """
    if len(adjs) != shape.k:
        raise ValueError(f"parallel_graph_layers needs {shape.k} adjacencies, got {len(adjs)}")
    mask = _as_bool(mask)
    k, f_out = shape.k, shape.out_dim
    allowed = torch.stack([prepare_adjacency(a, mask) for a in adjs], dim=-3)  # [..., K, M, M]
    if shape.kind == "gcn":
        a = allowed.to(x.dtype)
        d_inv_sqrt = a.sum(dim=-1).rsqrt()
        a = d_inv_sqrt.unsqueeze(-1) * a * d_inv_sqrt.unsqueeze(-2)          # [..., K, M, M]
        xw = grouped_linear(x, weight)
        # sum_k A_k (X W_k) = [A_1 .. A_K] @ [X W_1; ..; X W_K]: one matmul over K·M.
        a = a.transpose(-3, -2).flatten(-2)                                   # [..., M, K·M]
        xw = xw.unflatten(-1, (k, f_out)).transpose(-3, -2).flatten(-3, -2)
        out = torch.matmul(a, xw)                                             # [..., M, F_out]
    else:
        heads = shape.heads
        width = f_out // heads
        m = x.shape[-2]
        lead = list(range(x.ndim - 2))         # leading dims, kept in place by the permutes
        z = grouped_linear(x, weight).unflatten(-1, (k, f_out + 2 * heads))
        h, score_src, score_dst = z.split([f_out, heads, heads], dim=-1)    # [..., M, K, *]
        # Messages [..., H, K·M_j, C]: each head's aggregation over all K layers' senders is
        # one matmul, and the sum over layers happens inside it (as for the GCN above).
        v = h.unflatten(-1, (heads, width)).permute(*lead, -2, -3, -4, -1)   # [..., H, K, Mj, C]
        v = v.reshape(*v.shape[:-4], heads, k * m, width)
        score_src = score_src.flatten(-2).transpose(-1, -2)                 # [..., K·H, M]
        score_dst = score_dst.flatten(-2).transpose(-1, -2)
        # Scores in source-major layout [..., K·H, M_j, M_i]: the softmax then reduces over a
        # strided axis, vectorised along the contiguous target axis - about 1.8x faster on the
        # CPU than reducing rows of length M (M ~ 10 is too short to vectorise well).
        scores = F.leaky_relu(score_src.unsqueeze(-1) + score_dst.unsqueeze(-2),
                              shape.negative_slope)
        allowed_t = allowed.transpose(-1, -2).unsqueeze(-3)                  # [..., K, 1, Mj, Mi]
        scores = scores.unflatten(-3, (k, heads)).masked_fill(~allowed_t, float("-inf"))
        # Every column holds its self-loop, so the -inf fill cannot empty a softmax.
        alpha_t = torch.softmax(scores, dim=-2)                              # [..., K, H, Mj, Mi]
        alpha = alpha_t.permute(*lead, -3, -1, -4, -2)                       # [..., H, Mi, K, Mj]
        alpha = alpha.reshape(*alpha.shape[:-4], heads, m, k * m)
        out = torch.matmul(alpha, v)                                         # [..., H, Mi, C]
        out = out.transpose(-3, -2).flatten(-2)                              # [..., M, H·C]
    if bias is not None:
        out = out + (bias if bias.ndim == 1 else bias.reshape(bias.shape[0], *[1] * (out.ndim - 2),
                                                               bias.shape[-1]))
    return out * mask.unsqueeze(-1).to(out.dtype)


def parallel_graph_layers(layers: nn.ModuleList, x: Tensor, adjs: tuple[Tensor, ...],
                          mask: Tensor) -> Tensor:
    """``sum_k layers[k](x, adjs[k], mask)`` computed as one fused pass.

    The paper's net runs several graph layers of the same kind on the same input, each over its
    own adjacency.  Run one by one, every layer pays its own projection matmul, score
    construction, masked softmax and aggregation - a few dozen small ops each, which on a CPU
    cost more in per-op overhead than in arithmetic.  Here the layers' weights are stacked so
    that one projection, one softmax over ``[..., K·H, M, M]`` and one batched aggregation serve
    all ``K`` layers.  The parameters stay those of the individual layers (checkpoints are
    unchanged); the result equals the layer-by-layer sum up to float rounding.

    Args:
        layers: ``K`` layers, all ``DenseGATLayer`` (same heads/slope) or all ``DenseGCNLayer``,
            each ``F_in -> F_out``.
        x: ``[..., M, F_in]`` node features (finite in absent rows).
        adjs: ``K`` adjacencies ``[..., M, M]``.
        mask: ``[..., M]`` bool presence.

    Returns:
        ``[..., M, F_out]``; rows of absent slots are exactly 0.
    """
    return fused_layers_forward(fused_shape(layers), _fused_weight(layers), fused_bias(layers),
                                x, adjs, mask)
