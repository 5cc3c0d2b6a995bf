"""Print the robustness screen's tables (median % solved / LoS/h / % correct exits / crashes
per world, row and density) from the summary.csv files of ``results/robustness/screen2/<world>/``.

    .venv/bin/python results/robustness/make_table.py results/robustness/screen2
"""
import csv
import sys
from pathlib import Path

root = Path(sys.argv[1])
worlds = ["ideal", "latency1", "latency2", "noncompliant5", "noncompliant10", "wind10", "wind20",
          "response_bluesky", "response_double", "noise150", "noise500", "all", "all_noise"]
rows = {}
for w in worlds:
    for r in csv.DictReader(open(root / w / "summary.csv")):
        rows[(w, r["method"], float(r["density"]))] = r
methods = ["nominal", "mvp", "mvp_goalhold_inside", "GAT-rl_planner"]
for d in (1.0, 2.0):
    print(f"\n**{d:g}×**: % solved (change against the ideal world) / LoS/h / % correct exits"
          " / crashes\n")
    print("| world | " + " | ".join(methods) + " |")
    print("|---|" + "---|" * len(methods))
    for w in worlds:
        cells = []
        for m in methods:
            r = rows[(w, m, d)]
            base = float(rows[("ideal", m, d)]["conflicts_solved_pct_median"])
            s = float(r["conflicts_solved_pct_median"])
            delta = "" if w == "ideal" else f" ({s - base:+.1f})"
            los = float(r["los_per_hour_median"])
            exits, crashes = float(r["correct_exit_pct_median"]), float(r["crashes_median"])
            cells.append(f"{s:.1f}{delta} / {los:.2f} / {exits:.1f} / {crashes:g}")
        print(f"| {w} | " + " | ".join(cells) + " |")
