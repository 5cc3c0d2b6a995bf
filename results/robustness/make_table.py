"""Collect the robustness columns' ``<root>/<world>/summary.csv`` into one table.

Prints, per density, median % solved (change against the same row in the ideal world) / LoS/h /
% correct exits / crashes for every row and world, then whether each learned row is ahead of
MVP (more % solved, fewer LoS/h, 0 crashes) in each world.  With ``--csv OUT`` it also writes
every summary column of every cell, with the world in front and the changes against the ideal
world after it, into one CSV (written atomically).

    .venv/bin/python results/robustness/make_table.py results/robustness/screen2
    .venv/bin/python results/robustness/make_table.py results/robustness/table24h \
        --csv results/robustness/summary.csv

The worlds are the columns of ``worlds.sh`` (in its order); a world whose folder is missing is
named on stderr and left out.
"""
import argparse
import csv
import io
import re
import sys
from pathlib import Path

from marl_atc.atomic_io import atomic_write

HERE = Path(__file__).parent
RULES = ("nominal", "mvp", "mvp_vbuf", "mvp_goalhold_inside")


def worlds_sh() -> tuple[list[str], dict[str, str]]:
    """The column names (in order) and their overrides, read from ``worlds.sh``."""
    text = (HERE / "worlds.sh").read_text()
    overrides = dict(re.findall(r'^\s*\[(\w+)\]="([^"]*)"', text, flags=re.M))
    for name, value in re.findall(r'^W\[(\w+)\]="([^"]*)"', text, flags=re.M):
        overrides[name] = re.sub(r"\$\{W\[(\w+)\]\}", lambda m: overrides[m.group(1)], value)
    columns = re.search(r'^COLUMNS="([^"]*)"', text, flags=re.M).group(1).split()
    return columns, overrides


def load(root: Path) -> tuple[list[str], list[str], dict, dict[str, str]]:
    columns, overrides = worlds_sh()
    worlds, rows, methods = [], {}, []
    for w in columns:
        path = root / w / "summary.csv"
        if not path.is_file():
            print(f"note: {path} is missing; world {w!r} left out", file=sys.stderr)
            continue
        worlds.append(w)
        for r in csv.DictReader(open(path)):
            rows[(w, r["method"], float(r["density"]))] = r
            if r["method"] not in methods:
                methods.append(r["method"])
    if "ideal" not in worlds:
        sys.exit(f"error: {root}/ideal/summary.csv is needed (the changes are against it)")
    methods.sort(key=lambda m: (m not in RULES, RULES.index(m) if m in RULES else 0, m))
    return worlds, methods, rows, overrides


def med(r: dict, key: str) -> float:
    return float(r[f"{key}_median"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path)
    ap.add_argument("--csv", type=Path, default=None, help="write the combined summary here")
    args = ap.parse_args()
    worlds, methods, rows, overrides = load(args.root)
    densities = sorted({d for (_, _, d) in rows})
    for d in densities:
        print(f"\n**{d:g}×**: % solved (change against the ideal world) / LoS/h / % correct exits"
              " / crashes\n")
        print("| world | " + " | ".join(methods) + " |")
        print("|---|" + "---|" * len(methods))
        for w in worlds:
            cells = []
            for m in methods:
                r = rows.get((w, m, d))
                if r is None:
                    cells.append("–")
                    continue
                s = med(r, "conflicts_solved_pct")
                base = med(rows[("ideal", m, d)], "conflicts_solved_pct")
                delta = "" if w == "ideal" else f" ({s - base:+.1f})"
                cells.append(f"{s:.1f}{delta} / {med(r, 'los_per_hour'):.2f} / "
                             f"{med(r, 'correct_exit_pct'):.1f} / {med(r, 'crashes'):g}")
            print(f"| {w} | " + " | ".join(cells) + " |")
    learned = [m for m in methods if m not in RULES]
    print("\nAhead of MVP (more % solved, fewer LoS/h; crashes in brackets where not 0):\n")
    print("| world | " + " | ".join(f"{m} {d:g}×" for m in learned for d in densities) + " |")
    print("|---|" + "---|" * (len(learned) * len(densities)))
    for w in worlds:
        cells = []
        for m in learned:
            for d in densities:
                r, mvp = rows.get((w, m, d)), rows.get((w, "mvp", d))
                if r is None or mvp is None:
                    cells.append("–")
                    continue
                ds = med(r, "conflicts_solved_pct") - med(mvp, "conflicts_solved_pct")
                dl = med(r, "los_per_hour") - med(mvp, "los_per_hour")
                mark = "yes" if ds > 0 and dl < 0 else "no"
                crashes = med(r, "crashes")
                crash_note = f" [{crashes:g}]" if crashes else ""
                cells.append(f"{mark} ({ds:+.1f} / {dl:+.2f}){crash_note}")
        print(f"| {w} | " + " | ".join(cells) + " |")
    if args.csv is not None:
        first = next(iter(rows.values()))
        fields = ["world", "world_overrides"] + list(first) + [
            "conflicts_solved_pct_change", "los_per_hour_change", "correct_exit_pct_change"]
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        for w in worlds:
            for d in densities:
                for m in methods:
                    r = rows.get((w, m, d))
                    if r is None:
                        continue
                    base = rows[("ideal", m, d)]
                    out = {"world": w, "world_overrides": overrides.get(w, ""), **r}
                    for key in ("conflicts_solved_pct", "los_per_hour", "correct_exit_pct"):
                        out[f"{key}_change"] = f"{med(r, key) - med(base, key):.6g}"
                    writer.writerow(out)
        atomic_write(args.csv, lambda f: f.write(buf.getvalue().encode()))
        print(f"\nwrote {args.csv}", file=sys.stderr)


if __name__ == "__main__":
    main()
