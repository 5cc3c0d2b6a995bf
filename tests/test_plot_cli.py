"""The plot command (eval/plot.py): box plots regenerated from a results directory's runs.csv."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

from marl_atc.evaluation.metrics import LATER_COLUMNS, METRICS

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "eval" / "plot.py"

#: Six rows of results/baselines_24h/runs.csv (three methods, two densities, seed 0).  It was
#: written before the two solvable-conflict metrics existed, so it lacks their columns.
RUNS_CSV = """\
method,density,checkpoint,seed,duration_s,avg_delay_s,avg_extra_maneuvers,crashes,conflicts_solved_pct,correct_exit_pct,conflicts_solved_pair_pct,avg_extra_maneuvers_exited,los_per_hour,ipr,dep,dep_los,mean_aircraft,max_aircraft,n_spawned,n_exited,n_crashed,n_truncated,los_events,los_pairs,predicted_pairs
noop,1,,0,86400,nan,-19.43976898,606,0.6535947712,0,0.9803921569,nan,26.875,0.1103448276,0,0,7.992939815,22,1224,0,1212,12,645,645,725
nominal,1,,0,86400,0.07042253521,-0.241922121,0,52.2875817,98.09444905,94.60784314,-0.241922121,10.375,0.5203094778,-0.2868965517,-0.615503876,14.61064815,34,1224,1207,0,17,249,248,517
mvp,1,,0,86400,9.029850746,2.78026534,0,83.16993464,95.6053068,99.18300654,2.78026534,2.958333333,0.8860294118,-0.2496551724,-0.903875969,14.73715278,34,1224,1206,0,18,71,62,544
noop,1.5,,0,86400,nan,-19.52887701,935,0.5319148936,0,0.5319148936,nan,44.125,0.1218905473,0,0,12.2224537,28,1880,0,1870,10,1059,1059,1206
nominal,1.5,,0,86400,0.067132116,-0.1960257787,0,38.82978723,98.65735768,96.38297872,-0.1960257787,21.08333333,0.522317189,-0.1268656716,-0.5250236072,22.3369213,42,1880,1862,0,18,506,503,1053
mvp,1.5,,0,86400,9.551798175,3.62962963,0,81.91489362,95.11540526,99.36170213,3.62962963,5.708333333,0.9143101971,-0.03233830846,-0.9055712937,22.54236111,42,1880,1863,0,17,137,100,1167
"""


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=300)


@pytest.fixture(scope="module")
def plot_module():
    """eval/plot.py imported as a module (it is a script, not part of the package)."""
    spec = importlib.util.spec_from_file_location("eval_plot", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_plot_cli_writes_one_box_plot_per_metric_present(tmp_path):
    results = tmp_path / "results"
    results.mkdir()
    (results / "runs.csv").write_text(RUNS_CSV)
    out = tmp_path / "out"
    proc = run_cli(str(results), "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    header = RUNS_CSV.splitlines()[0].split(",")
    expected = {f"box_{m}.png" for m in METRICS if m in header}
    later = [m for m in METRICS if m in LATER_COLUMNS]  # the solvable and separation metrics
    assert len(later) == 7 and len(expected) == len(METRICS) - len(later)   # absent here
    written = {p.name for p in (out / "plots").iterdir()}
    assert written == expected                         # no empty plot, no leftover .tmp file
    for name in expected:
        data = (out / "plots" / name).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 1000, name
    assert sorted(p.name for p in results.iterdir()) == ["runs.csv"]   # --out: input untouched
    assert "wrote 13 plots" in proc.stdout


def test_plot_cli_missing_runs_csv_fails_clearly(tmp_path):
    proc = run_cli(str(tmp_path), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert "no runs.csv in" in proc.stderr and str(tmp_path) in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()             # nothing written


@pytest.mark.parametrize("text, message", [
    ("", "holds no runs"),
    (RUNS_CSV.splitlines()[0] + "\n", "holds no runs"),
    (RUNS_CSV[:-40], "line 7 has"),                                        # truncated write
    (RUNS_CSV.replace(",606,", ",many,"), "not a marl_atc runs.csv"),      # non-numeric metric
    ("a,b\n1,2\n", "lacks columns"),
    (b"\x89PNG\r\n\x1a\n\xff\xfe".decode("latin-1"), "not a text CSV file"),
])
def test_corrupt_runs_csv_is_a_clear_error(tmp_path, plot_module, text, message):
    (tmp_path / "runs.csv").write_bytes(text.encode("latin-1"))
    with pytest.raises(plot_module.PlotError, match=message) as info:
        plot_module.plot_results(tmp_path, tmp_path / "out")
    assert str(tmp_path / "runs.csv") in str(info.value)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("methods", [
    ["noop", "nominal", "mvp", "mvp_goalhold_inside", "GAT-dagger_k0",
     "GAT-rl_goalhold_inside16m"],                                  # the quickstart's rows
    ["GAT-rl_goalhold_inside16m"],                                  # the narrowest figure
    ["mvp", "averyveryverylongnamewithoutseparators", "anotherlongnamewithoutaseparator"],
])
def test_box_plot_labels_never_collide_and_titles_fit(tmp_path, methods):
    """Method labels are wrapped at ``-``/``_`` into the slot of each box; where a piece is
    still too long they are rotated onto one line each; a long title is wrapped to the
    figure's width (it used to run past a narrow figure's edge)."""
    from unittest import mock

    import matplotlib.pyplot as plt

    from marl_atc.evaluation import report

    assert report._wrap_label("GAT-rl_goalhold_inside16m", 14) == "GAT-rl_\ngoalhold_\ninside16m"
    rows = [{**{m: 1.0 for m in METRICS}, "method": m, "density": 1.0} for m in methods]
    with mock.patch("matplotlib.pyplot.close") as close:
        report.box_plots(rows, tmp_path, metrics=["avg_extra_maneuvers"])
    fig = close.call_args.args[0]
    fig.canvas.draw()
    ax = fig.axes[0]
    labels = ax.get_xticklabels()
    if labels[0].get_rotation() == 0:
        boxes = [t.get_window_extent() for t in labels]
        assert all(a.x1 < b.x0 for a, b in zip(boxes, boxes[1:], strict=False)), methods
    else:   # rotated: parallel single lines, which do not cross
        assert all("\n" not in t.get_text() for t in labels)
        assert "averyveryverylongnamewithoutseparators" in methods
    title = ax.title.get_window_extent()
    assert 0 <= title.x0 and title.x1 <= fig.bbox.width
    plt.close(fig)
