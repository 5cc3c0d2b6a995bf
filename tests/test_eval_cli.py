"""The evaluation CLI (eval/evaluate.py, conf/evaluate.yaml) and its runner."""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from marl_atc.evaluation.config import EvalConfig, register_configs
from marl_atc.evaluation.metrics import METRICS
from marl_atc.evaluation.report import (
    LOS_SEVERITY_COLUMNS,
    TABLE_I_METRICS,
    run_columns,
    summary_columns,
)
from marl_atc.evaluation.runner import EvalError, run_evaluation

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "eval" / "evaluate.py"
OUTPUTS = ("runs.csv", "summary.csv", "summary.md", "metrics.md", "timing.json")


def run_cli(*overrides: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, str(SCRIPT), *overrides, "progress=false"],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)


def read_csv(path: Path) -> list[dict]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def make_checkpoint(path: Path, layer: str = "gat", density: float = 1.0, seed: int = 0):
    from marl_atc.checkpoint import save_checkpoint
    from marl_atc.models import GraphNet, ModelConfig
    from marl_atc.sim import obs_dim

    torch.manual_seed(seed)
    net = GraphNet(obs_dim(0), 7, layer)
    cfg = {"model": dataclasses.asdict(ModelConfig(layer=layer)), "sim": {"n_intruders": 0},
           "density": density}
    return save_checkpoint(path, {"format_version": 1, "actor": net.state_dict(), "critic": {},
                                  "optimizer": {}, "rng": {}, "config": cfg, "counters": {},
                                  "actor_spec": {"obs_dim": obs_dim(0), "n_actions": 7}})


def test_cli_baselines_writes_everything_and_refuses_second_run(tmp_path):
    out = tmp_path / "res"
    proc = run_cli("baselines=[noop,nominal,mvp]", "densities=[1.0,1.5]", "seeds=[0,1]",
                   "duration_s=1800", f"out_dir={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name in OUTPUTS:
        assert (out / name).is_file(), name
    runs = read_csv(out / "runs.csv")
    assert list(runs[0]) == run_columns()
    assert len(runs) == 3 * 2 * 2
    assert {(r["method"], r["density"]) for r in runs} == {
        (m, d) for m in ("noop", "nominal", "mvp") for d in ("1", "1.5")}
    summary = read_csv(out / "summary.csv")
    assert list(summary[0]) == summary_columns()
    assert len(summary) == 6 and all(r["n_runs"] == "2" for r in summary)
    for m in TABLE_I_METRICS:
        assert f"{m}_median" in summary[0] and f"{m}_iqr" in summary[0]
    noop = [r for r in runs if r["method"] == "noop"]
    assert all(float(r["dep"]) == 0.0 for r in noop)           # its own twin
    md = (out / "summary.md").read_text()
    assert "paper GAT" in md and "Avg # mnvr. more than necessary" in md
    assert md.startswith("# 30-minute evaluation: summary\n")      # the day flown, duration_s
    assert "denominator" in (out / "metrics.md").read_text().lower()
    plots = sorted(p.name for p in (out / "plots").iterdir())
    assert "traffic_hour.png" in plots and "box_crashes.png" in plots
    assert len([p for p in plots if p.startswith("box_")]) == len(METRICS)
    assert not list(out.glob(".*.tmp"))                         # atomic writes left nothing
    # the separation-safety columns: bootstrap intervals around the medians, LoS severity per
    # event, NMAC rate
    for r in summary:
        for m in METRICS:
            med, lo, hi = (float(r[f"{m}_{k}"]) for k in ("median", "ci_lo", "ci_hi"))
            assert (math.isnan(med) and math.isnan(lo)) or lo <= med <= hi, (m, r)
        assert not math.isnan(float(r["nmac_per_h_median"]))
    severity = read_csv(out / "los_severity.csv")
    assert list(severity[0]) == list(LOS_SEVERITY_COLUMNS)
    for key in {(r["method"], r["density"], r["seed"]) for r in runs}:
        rows = [e for e in severity if (e["method"], e["density"], e["seed"]) == key]
        run = next(r for r in runs if (r["method"], r["density"], r["seed"]) == key)
        assert len(rows) == int(run["los_events"])
        if rows:
            assert float(run["los_min_sep_min_m"]) == min(float(e["min_sep_m"]) for e in rows)
    assert all(0 <= float(e["min_sep_norm"]) < 1 and float(e["min_sep_m"]) < 10_000
               for e in severity)
    md = (out / "metrics.md").read_text()
    assert "percentile-bootstrap" in md and "2000 times" in md and "152.4 m" in md
    assert "## Separation safety" in (out / "summary.md").read_text()

    before = (out / "runs.csv").read_bytes()
    again = run_cli("baselines=[noop]", "seeds=[0]", "duration_s=600", f"out_dir={out}")
    assert again.returncode == 2
    assert "already holds results" in again.stderr and "overwrite=true" in again.stderr
    assert (out / "runs.csv").read_bytes() == before


#: runs.csv and summary.csv as they were before the separation-safety columns: a reader that
#: indexes them by position keeps working, the new columns come after these.
OLD_METRICS = ("avg_delay_s", "avg_extra_maneuvers", "crashes", "conflicts_solved_pct",
               "correct_exit_pct", "solvable_conflicts_pct", "solved_of_solvable_pct",
               "conflicts_solved_pair_pct", "avg_extra_maneuvers_exited", "los_per_hour", "ipr",
               "dep", "dep_los", "mean_aircraft", "max_aircraft")
OLD_RUN_COLUMNS = ("method", "density", "checkpoint", "seed", "duration_s", *OLD_METRICS,
                   "n_spawned", "n_exited", "n_crashed", "n_truncated", "los_events",
                   "los_pairs", "predicted_pairs", "unavoidable_los_events")


def test_older_columns_keep_their_positions():
    old_summary = ["method", "density", "n_runs"]
    for m in OLD_METRICS:
        old_summary += [f"{m}_median", f"{m}_iqr"]
    runs, summary = run_columns(), summary_columns()
    assert runs[:len(OLD_RUN_COLUMNS)] == list(OLD_RUN_COLUMNS)
    assert runs[len(OLD_RUN_COLUMNS):] == ["los_min_sep_median_m", "los_min_sep_min_m",
                                           "los_min_sep_norm_median", "los_min_sep_norm_min",
                                           "nmac_per_h", "nmac_events"]
    assert summary[:len(old_summary)] == old_summary
    new = summary[len(old_summary):]
    assert new[:10] == [f"{m}_{k}" for m in ("los_min_sep_median_m", "los_min_sep_min_m",
                                             "los_min_sep_norm_median", "los_min_sep_norm_min",
                                             "nmac_per_h") for k in ("median", "iqr")]
    assert new[10:] == [f"{m}_{k}" for m in METRICS for k in ("ci_lo", "ci_hi")]


def test_typo_fails_at_compose_time():
    from hydra import compose, initialize_config_dir
    from hydra.errors import ConfigCompositionException

    register_configs()
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("evaluate", overrides=["seeds=[3]", "mvp.mode=horizontal"])
        assert cfg.seeds == [3] and cfg.mvp.mode == "horizontal"
        for bad in ("seedz=[1]", "duration_s=abc", "mvp.lookahed_s=10"):
            with pytest.raises(ConfigCompositionException):
                compose("evaluate", overrides=[bad])


def quick(out: Path, **kw) -> EvalConfig:
    base = dict(baselines=["noop", "mvp"], densities=[1.0], seeds=[0, 1], duration_s=900.0,
                out_dir=str(out), progress=False, plots=False)
    base.update(kw)
    return EvalConfig(**base)


def test_summary_is_deterministic(tmp_path):
    a = run_evaluation(quick(tmp_path / "a", baselines=["noop", "random", "mvp"]), log=lambda s: 0)
    b = run_evaluation(quick(tmp_path / "b", baselines=["noop", "random", "mvp"]), log=lambda s: 0)
    for name in ("summary.csv", "runs.csv", "los_severity.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes()


@pytest.mark.parametrize("kind", ["missing", "corrupt", "not_a_checkpoint"])
def test_bad_checkpoint_is_reported_before_any_work(tmp_path, kind):
    good = make_checkpoint(tmp_path / "good" / "final.pt")
    bad = tmp_path / "bad" / "final.pt"
    if kind != "missing":
        bad.parent.mkdir()
        if kind == "corrupt":
            bad.write_bytes(good.read_bytes()[: 400])
        else:
            torch.save({"hello": 1}, bad)
    out = tmp_path / "out"
    with pytest.raises(EvalError, match=str(bad).replace("\\", "\\\\")):
        run_evaluation(quick(out, checkpoints=[str(good), str(bad)]), log=lambda s: 0)
    assert not out.exists()


def test_cli_corrupt_checkpoint_exit_code(tmp_path):
    bad = tmp_path / "final.pt"
    bad.write_bytes(b"not a checkpoint")
    out = tmp_path / "out"
    proc = run_cli(f"checkpoints=[{bad}]", "baselines=[]", f"out_dir={out}")
    assert proc.returncode == 2
    assert "cannot load checkpoint" in proc.stderr and str(bad) in proc.stderr
    assert not out.exists()


def test_sweep_dir_groups_checkpoints_into_cells(tmp_path):
    sweep = tmp_path / "sweep"
    for k in range(2):
        make_checkpoint(sweep / f"gat_s{k}" / "final.pt", "gat", 1.0, seed=k)
    make_checkpoint(sweep / "gcn_s0" / "final.pt", "gcn", 1.0, seed=5)
    make_checkpoint(sweep / "gat_d15" / "final.pt", "gat", 1.5, seed=7)
    logs: list[str] = []
    out = run_evaluation(quick(tmp_path / "out", sweep_dir=str(sweep), baselines=["noop"],
                               duration_s=300.0), log=logs.append)
    runs = read_csv(out / "runs.csv")
    cells = {}
    for r in runs:
        cells.setdefault((r["method"], r["density"]), []).append(r)
    # densities=[1.0]: the 1.5x checkpoint is skipped with a warning.
    assert set(cells) == {("noop", "1"), ("GAT", "1"), ("GCN", "1")}
    assert len(cells[("GAT", "1")]) == 2 * 2          # 2 checkpoints × 2 seeds, one batch
    assert {r["checkpoint"] for r in cells[("GAT", "1")]} == {
        str(sweep / "gat_s0" / "final.pt"), str(sweep / "gat_s1" / "final.pt")}
    assert any("gat_d15" in line and "not evaluated" in line for line in logs)
    summary = read_csv(out / "summary.csv")
    assert [(r["method"], r["n_runs"]) for r in summary] == [("noop", "2"), ("GAT", "4"),
                                                             ("GCN", "2")]


def test_checkpoint_count_is_a_warning_on_the_protocol_day_and_a_note_on_a_shorter_one():
    """Five checkpoints per cell is the 24-hour protocol's: a demonstration day (the
    quickstart's two hours) is not the protocol anyway, so there it is a plain note."""
    from types import SimpleNamespace

    from marl_atc.evaluation.runner import plan_cells

    ck = SimpleNamespace(path=Path("a/final.pt"), method="GAT", density=1.0)
    for duration_s, prefix in ((86_400.0, "warning: "), (7200.0, "note: ")):
        lines: list[str] = []
        plan_cells(EvalConfig(baselines=[], densities=[1.0], duration_s=duration_s), [ck],
                   warn=lines.append)
        assert len(lines) == 1 and lines[0].startswith(prefix), lines
        assert "has 1 checkpoint (" in lines[0]


def test_help_lists_only_the_evaluation_keys():
    """conf/ is shared with training: --help must not offer its groups (model=gcn would then
    fail), but the evaluation's own keys and defaults."""
    proc = subprocess.run([sys.executable, str(SCRIPT), "--help"], capture_output=True,
                          text=True, cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                          timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for word in ("model:", "variant:", "Configuration groups", "gcn"):
        assert word not in proc.stdout, word
    for key in ("sweep_dir", "checkpoints", "learned_density", "out_dir: results/eval"):
        assert key in proc.stdout, key


def test_merge_of_split_jobs_equals_one_job(tmp_path):
    """Cells flown by two jobs and merged summarise like one job flying both (up to the
    10-digit rounding of runs.csv); a duplicated run is refused."""
    import math

    from marl_atc.evaluation.merge import merge_results

    def job(name, baselines):
        cfg = EvalConfig(baselines=baselines, densities=[1.0], seeds=[0, 1], duration_s=1200,
                         out_dir=str(tmp_path / name), progress=False, plots=False)
        return run_evaluation(cfg, log=lambda _m: None)

    both, a, b = job("both", ["noop", "mvp"]), job("a", ["noop"]), job("b", ["mvp"])
    merged = merge_results([a, b], tmp_path / "merged")
    one, two = read_csv(both / "summary.csv"), read_csv(merged / "summary.csv")
    assert [r["method"] for r in one] == [r["method"] for r in two]
    for r1, r2 in zip(one, two, strict=True):
        for col in summary_columns():
            if col == "method":
                continue
            x, y = float(r1[col]), float(r2[col])
            assert (math.isnan(x) and math.isnan(y)) or math.isclose(x, y, rel_tol=1e-8,
                                                                       abs_tol=1e-9), col
    # the per-event severity files are joined
    assert sorted((merged / "los_severity.csv").read_text().splitlines()) == sorted(
        (both / "los_severity.csv").read_text().splitlines())
    with pytest.raises(ValueError, match="more than one input"):
        merge_results([a, a], tmp_path / "dup")
    with pytest.raises(FileExistsError):
        merge_results([a, b], tmp_path / "merged")


def test_expert_agreement_script(tmp_path):
    """eval/expert_agreement.py runs on a checkpoint and reports shares in [0, 1]; a missing
    checkpoint is a clear error (exit 2)."""
    ck = make_checkpoint(tmp_path / "ck.pt")
    script = SCRIPT.parent / "expert_agreement.py"
    proc = subprocess.run([sys.executable, str(script), str(ck), "--hours", "0.1",
                           "--airspaces", "2"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "agreement on resolution steps" in proc.stdout
    share = float(proc.stdout.split("resolution steps:")[1].split()[0])
    assert 0.0 <= share <= 1.0
    bad = subprocess.run([sys.executable, str(script), str(tmp_path / "nope.pt")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "not found" in bad.stderr


def test_expert_agreement_learning_curve_and_saved_fit(tmp_path):
    """--fit-airspaces fine-tunes once per k on the first k airspaces' labels and reports each
    on the fresh day; --save-fitted writes a loadable checkpoint under a variant name of its
    own; out-of-range k and --save-fitted without --fit-epochs are clear errors."""
    from marl_atc.baselines.checkpoint import load_actor

    ck = make_checkpoint(tmp_path / "ck.pt")
    script = SCRIPT.parent / "expert_agreement.py"
    out = tmp_path / "fit.pt"
    base = [sys.executable, str(script), str(ck), "--hours", "0.05", "--airspaces", "2"]
    proc = subprocess.run([*base, "--fit-epochs", "1", "--fit-airspaces", "1,2",
                           "--fresh-airspaces", "1", "--save-fitted", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for k in (1, 2):
        assert f"fine-tuned 1 epochs on {k} of 2 airspaces, on the fresh day" in proc.stdout
    _, conf = load_actor(out)
    _, src_conf = load_actor(ck)
    assert conf["variant"] == f"{src_conf.get('variant', 'policy')}_fit2"
    for extra, msg in ((["--fit-epochs", "1", "--fit-airspaces", "3"], "1..--airspaces"),
                       (["--fit-epochs", "1", "--fit-airspaces", "a"], "comma-separated"),
                       (["--save-fitted", str(tmp_path / "x.pt")], "need --fit-epochs")):
        bad = subprocess.run([*base, *extra], capture_output=True, text=True, timeout=120)
        assert bad.returncode == 2 and msg in bad.stderr, bad.stderr
    assert not (tmp_path / "x.pt").exists()


def test_expert_agreement_memory_probe(tmp_path):
    """--prev-action checks the planner's history, then fits the same labels with and without
    the previous action; it refuses --save-fitted and needs --fit-epochs."""
    ck = make_checkpoint(tmp_path / "ck.pt")
    script = SCRIPT.parent / "expert_agreement.py"
    base = [sys.executable, str(script), str(ck), "--hours", "0.05", "--airspaces", "2",
            "--expert", "planner", "--prev-action"]
    proc = subprocess.run([*base, "--fit-epochs", "1"], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "history check: a fresh planner" in proc.stdout
    checked = proc.stdout.split("chooses as the live one in ")[1].split()
    assert checked[0] == checked[2]                         # n of n aircraft-steps
    for arm in ("no memory (previous action zeroed)", "previous action"):
        assert f"fine-tuned 1 epochs on 2 of 2 airspaces, {arm}, on the fresh day" in proc.stdout
    assert "onsets:" in proc.stdout
    for extra, msg in (([], "need --fit-epochs"),
                       (["--fit-epochs", "1", "--save-fitted", str(tmp_path / "x.pt")],
                        "writes no checkpoint")):
        bad = subprocess.run([*base, *extra], capture_output=True, text=True, timeout=120)
        assert bad.returncode != 0 and msg in bad.stderr, bad.stderr
    assert not (tmp_path / "x.pt").exists()


def test_summary_title_states_the_day_length_and_every_metric_has_a_plot_label():
    from marl_atc.evaluation.metrics import METRICS
    from marl_atc.evaluation.report import METRIC_LABELS, summary_markdown, summary_title

    assert summary_title(86400.0) == "24-hour evaluation: summary"
    assert summary_title(7200) == "2-hour evaluation: summary"
    assert summary_title([7200.0, 7200.0]) == "2-hour evaluation: summary"
    assert summary_title([86400.0, 7200.0]) == "Evaluation (2-hour and 24-hour days): summary"
    assert summary_markdown([], {"duration_s": 7200.0}).startswith("# 2-hour evaluation")
    assert set(METRIC_LABELS) == set(METRICS)
    assert all(title and "_" not in title and ylabel for title, ylabel in METRIC_LABELS.values())
