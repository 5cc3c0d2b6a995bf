"""Own dense masked GCN/GAT layers vs. ``torch_geometric.nn.dense`` (forward + backward).

Run: ``.venv/bin/python benchmarks/bench_layers.py [--batch 64 --nodes 20 --dim 128]``.

For each layer kind it copies the own layer's weights into PyG's, checks that both give the same
output on the same masked graph (PyG gets the adjacency pre-masked, since it does not mask
columns itself), checks that both run under ``torch.vmap``, and prints the median time of one
forward + backward call.  Also times the full ``GraphNet`` actor for scale.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch

# Runnable as a plain script from a checkout that is not pip-installed.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from marl_atc.models import DenseGATLayer, DenseGCNLayer, make_actor_net  # noqa: E402

try:
    from torch_geometric.nn.dense import DenseGATConv, DenseGCNConv
except ImportError:  # pragma: no cover - PyG is an optional comparison only
    DenseGATConv = DenseGCNConv = None


def _time(fn: Callable[[], torch.Tensor], repeats: int, warmup: int = 10) -> float:
    """Median seconds of ``fn()`` followed by ``.sum().backward()``."""
    for _ in range(warmup):
        fn().sum().backward()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn().sum().backward()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def _pyg_pair(kind: str, dim: int, heads: int):
    """Own layer and a PyG layer holding the same weights."""
    if kind == "gcn":
        own = DenseGCNLayer(dim, dim)
        pyg = DenseGCNConv(dim, dim)
        with torch.no_grad():
            pyg.lin.weight.copy_(own.lin.weight)
            pyg.bias.copy_(torch.randn(dim) * 0.1)
            own.bias.copy_(pyg.bias)
    else:
        own = DenseGATLayer(dim, dim, heads=heads)
        pyg = DenseGATConv(dim, dim // heads, heads=heads)
        with torch.no_grad():
            pyg.lin.weight.copy_(own.lin.weight)
            pyg.att_src.copy_(own.att_src.view(1, 1, heads, -1))
            pyg.att_dst.copy_(own.att_dst.view(1, 1, heads, -1))
            pyg.bias.copy_(torch.randn(dim) * 0.1)
            own.bias.copy_(pyg.bias)
    return own, pyg


def _pyg_call(pyg, x, adj, mask):
    """PyG needs [B, N, F], a pre-masked float adjacency; flatten leading dims around it."""
    lead, n = x.shape[:-2], x.shape[-2]
    keep = mask.unsqueeze(-1) & mask.unsqueeze(-2)
    a = (adj & keep).to(x.dtype).reshape(-1, n, n)
    out = pyg(x.reshape(-1, n, x.shape[-1]), a, mask.reshape(-1, n))
    return out.reshape(*lead, n, -1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--nodes", type=int, default=20)
    parser.add_argument("--dim", type=int, default=128)
    parser.add_argument("--heads", type=int, default=4)
    parser.add_argument("--present", type=float, default=0.75, help="fraction of slots present")
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: default)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    b, n, d = args.batch, args.nodes, args.dim
    x = torch.randn(b, n, d, requires_grad=True)
    mask = torch.rand(b, n) < args.present
    adj = torch.rand(b, n, n) < 0.3
    adj = (adj | adj.transpose(-1, -2)) & ~torch.eye(n, dtype=torch.bool)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, "
          f"x [{b}, {n}, {d}], {mask.float().mean():.2f} present, forward+backward median")

    for kind in ("gcn", "gat"):
        if DenseGCNConv is None:
            own = DenseGCNLayer(d, d) if kind == "gcn" else DenseGATLayer(d, d, heads=args.heads)
            t_own = _time(lambda: own(x, adj, mask), args.repeats)
            print(f"{kind}: own {t_own * 1e3:7.3f} ms   (torch_geometric not installed)")
            continue
        own, pyg = _pyg_pair(kind, d, args.heads)
        with torch.no_grad():
            ref = own(x, adj, mask)
            got = _pyg_call(pyg, x, adj, mask)
            err = (ref - got).abs().max().item()
        vmap_ok = {}
        for name, f in (("own", lambda xx, aa, mm: own(xx, aa, mm)),
                        ("pyg", lambda xx, aa, mm: _pyg_call(pyg, xx, aa, mm))):
            try:
                with torch.no_grad():
                    v = torch.vmap(f)(x.view(4, -1, n, d), adj.view(4, -1, n, n),
                                      mask.view(4, -1, n))
                vmap_ok[name] = torch.allclose(v.reshape(b, n, d), ref, atol=1e-5)
            except Exception as exc:  # report, do not crash the benchmark
                vmap_ok[name] = f"fails ({type(exc).__name__})"
        t_own = _time(lambda: own(x, adj, mask), args.repeats)
        t_pyg = _time(lambda: _pyg_call(pyg, x, adj, mask), args.repeats)
        print(f"{kind}: own {t_own * 1e3:7.3f} ms | PyG dense {t_pyg * 1e3:7.3f} ms | "
              f"max |own - PyG| {err:.1e} | vmap own={vmap_ok['own']} pyg={vmap_ok['pyg']}")

    obs = torch.randn(b, n, 9)
    for kind in ("gcn", "gat"):
        net = make_actor_net(9, layer=kind)
        t_net = _time(lambda: net(obs, mask, adj, adj, adj), max(args.repeats // 4, 10))
        print(f"GraphNet actor ({kind}), obs [{b}, {n}, 9]: {t_net * 1e3:7.3f} ms")


if __name__ == "__main__":
    main()
