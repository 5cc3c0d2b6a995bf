"""train/plot_third_party.py: the held-out learning curve of a third-party learner."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "train" / "plot_third_party.py"


def run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True,
                          text=True, cwd=ROOT, timeout=120)


def test_plots_the_curve_beside_the_baselines(tmp_path):
    point = {"solved_pct": 50.0, "los_per_h": 10.0, "return": 100.0}
    metrics = {"args": {"algo": "maskable_ppo"}, "evaluation": {
        "seeds": [1000, 1001],
        "methods": {"noop": {"solved_pct": 17.0, "los_per_h": 25.0, "return": -4000.0},
                    "mvp": {"solved_pct": 90.0, "los_per_h": 1.6, "return": 7000.0}},
        "curve": [{"iteration": 0, **point}, {"iteration": 25, **point, "solved_pct": 60.0}]}}
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps(metrics))
    out = tmp_path / "plots" / "curve.png"
    proc = run(path, "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_run_without_a_curve_is_refused_and_nothing_is_written(tmp_path):
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps({"evaluation": {"methods": {}}}))
    out = tmp_path / "curve.png"
    proc = run(path, "--out", out)
    assert proc.returncode == 2 and "evaluation.curve" in proc.stderr and not out.exists()
    path.write_text("{not json")
    proc = run(path, "--out", out)
    assert proc.returncode == 2 and "cannot read" in proc.stderr and not out.exists()


def test_plots_a_torchrl_or_skrl_run_under_its_learner_name(tmp_path):
    """``train/torchrl_mappo.py`` and ``train/skrl_ippo.py`` name their learner in
    ``learner`` (they have no ``--algo``): the plot takes it as the curve's label."""
    point = {"solved_pct": 50.0, "los_per_h": 10.0, "return": 100.0}
    metrics = {"args": {"policy": "mlp"}, "learner": "torchrl_ippo_mlp", "evaluation": {
        "seeds": [1000], "methods": {"random": point},
        "curve": [{"iteration": 0, **point}, {"iteration": 5, **point}]}}
    path = tmp_path / "metrics.json"
    path.write_text(json.dumps(metrics))
    out = tmp_path / "curve.png"
    proc = run(path, "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    sys.path.insert(0, str(SCRIPT.parent))
    try:
        import plot_third_party
    finally:
        sys.path.remove(str(SCRIPT.parent))
    assert plot_third_party.load_curve(path)[3] == "torchrl_ippo_mlp"
