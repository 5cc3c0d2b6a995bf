"""eval/bluesky_los_count.py (the count comparison of docs/bluesky.md): the ``ours`` count is the
evaluation's own LoS count, ``compare`` tabulates shared pairs, and bad input exits 2."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

from marl_atc.baselines import make_policy
from marl_atc.evaluation.config import TRAFFIC_PRESETS
from marl_atc.evaluation.protocol import day_config, fly

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("bluesky_los_count",
                                               ROOT / "eval" / "bluesky_los_count.py")
tool = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(tool)


def test_ours_is_the_evaluation_count_and_compare_shares_every_pair(tmp_path, capsys):
    out = tmp_path / "ours.json"
    assert tool.main(["ours", "nominal", "--seed", "0", "--hours", "1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    run = fly(make_policy("nominal"),
              day_config(1.0, 3600.0, pairs_per_day_at_1x=TRAFFIC_PRESETS["spec"]), [0],
              compute_nominal=False)[0]
    assert data["counts"] == {"ours_nominal": run.los_events} and run.los_events > 0
    capsys.readouterr()
    assert tool.main(["compare", str(out), str(out)]) == 0
    table = capsys.readouterr().out
    n_pairs = len({(a, b) for _, a, b in data["events"]["ours_nominal"]})
    assert f"| ours_nominal | {run.los_events} | {n_pairs} | {n_pairs} |" in table


def test_bad_input_exits_2(tmp_path):
    assert tool.main(["scenario", str(tmp_path / "missing.scn")]) == 2
    assert tool.main(["ours", "nominal", "mvp"]) == 2
