"""The ensemble of trained actors (marl_atc/models/ensemble.py, export_ensemble, load_actor):
its logits are the members' mean (checked against a plain loop), it flies like a policy, and
bad members are refused before anything is written."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from marl_atc.baselines import make_policy
from marl_atc.baselines.checkpoint import load_actor
from marl_atc.checkpoint import export_ensemble, save_checkpoint
from marl_atc.evaluation.protocol import day_config, fly
from marl_atc.models import EnsembleActor, GraphNet, ModelConfig
from marl_atc.sim import obs_dim

ROOT = Path(__file__).resolve().parents[1]


def _checkpoint(path: Path, seed: int, n_intruders: int = 0, variant: str = "demo") -> Path:
    torch.manual_seed(seed)
    net = GraphNet(obs_dim(n_intruders), 7, "gat")
    cfg = {"model": dataclasses.asdict(ModelConfig(layer="gat")),
           "sim": {"n_intruders": n_intruders}, "density": 1.0, "variant": variant}
    return save_checkpoint(path, {"format_version": 1, "actor": net.state_dict(), "critic": {},
                                  "optimizer": {}, "rng": {}, "config": cfg, "counters": {},
                                  "actor_spec": {"obs_dim": obs_dim(n_intruders),
                                                 "n_actions": 7}})


def _inputs(batch: tuple[int, ...], m: int, f: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(*batch, m, f, generator=g)
    mask = torch.rand(*batch, m, generator=g) > 0.3
    pair = mask.unsqueeze(-1) & mask.unsqueeze(-2)
    adj = [(torch.rand(*batch, m, m, generator=g) > 0.5) & pair for _ in range(3)]
    return obs, mask, *adj


@pytest.mark.parametrize("batch", [(), (4,), (2, 3)])
def test_ensemble_logits_are_the_members_mean(batch):
    """Stacked (inference) and member-by-member (autograd) paths both equal a plain loop over
    the members, for unbatched and batched inputs."""
    torch.manual_seed(0)
    nets = [GraphNet(obs_dim(0), 7, "gat").eval() for _ in range(3)]
    ens = EnsembleActor(nets)
    x = _inputs(batch, 6, obs_dim(0))
    with torch.no_grad():
        ref = sum(net(*x) for net in nets) / 3
        stacked = ens(*x)
    assert stacked.shape == (*batch, 6, 7)
    torch.testing.assert_close(stacked, ref, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(ens(*x).detach(), ref, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="two or more"):
        EnsembleActor(nets[:1])


def test_exported_ensemble_loads_names_and_flies(tmp_path):
    """export_ensemble -> load_actor gives the ensemble; the method is named after the first
    member's variant; an ensemble of copies of one net flies exactly that net's day."""
    a, b = _checkpoint(tmp_path / "a.pt", 0), _checkpoint(tmp_path / "b.pt", 1)
    export_ensemble([a, b], tmp_path / "ab.pt")
    net, conf = load_actor(tmp_path / "ab.pt")
    assert isinstance(net, EnsembleActor) and conf["variant"] == "demo_ens2"
    assert make_policy(tmp_path / "ab.pt").name == "GAT-demo_ens2"
    export_ensemble([a, a, a], tmp_path / "aaa.pt", variant="copies")
    cfg = day_config(1.0, 1200.0)
    same = fly(make_policy(str(tmp_path / "aaa.pt")), cfg, [3])[0]
    one = fly(make_policy(str(a)), cfg, [3])[0]
    assert (same.los_events, same.n_spawned) == (one.los_events, one.n_spawned)
    np.testing.assert_array_equal(same.records, one.records)


def test_ensemble_refuses_bad_members(tmp_path):
    """Fewer than two members, members of another observation, a missing member: a clear
    error naming the problem, and no output file (the CLI exits 2)."""
    a = _checkpoint(tmp_path / "a.pt", 0)
    other = _checkpoint(tmp_path / "o.pt", 1, n_intruders=2)
    out = tmp_path / "x.pt"
    with pytest.raises(ValueError, match="two or more"):
        export_ensemble([a], out)
    with pytest.raises(ValueError, match="'sim' settings differ"):
        export_ensemble([a, other], out)
    with pytest.raises(FileNotFoundError):
        export_ensemble([a, tmp_path / "missing.pt"], out)
    assert not out.exists()
    script = ROOT / "train" / "export_checkpoints.py"
    proc = subprocess.run([sys.executable, str(script), "--ensemble", str(out), str(a),
                           str(other)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "differ" in proc.stderr and not out.exists()
