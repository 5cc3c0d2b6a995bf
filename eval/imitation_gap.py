"""The imitation gap of students against their teacher (marl_atc/evaluation/imitation_gap.py).

    python eval/imitation_gap.py CHECKPOINT [CHECKPOINT ...] --teacher mvp_goalhold
        [--density 1.0] [--seeds 0 1] [--hours 6] [--agreement-hours 1] [--out gap.csv]

Prints, per student: its figures on the same days as the teacher (% solved, LoS/h, delay,
correct exits, crashes; median over the seeds) with the difference to the teacher, and its
action agreement in the teacher's own states (all steps, the teacher's resolution steps, and
those split into holds and conflict resolutions).  ``--out`` writes the same as CSV
(atomically).  Any policy name (``nominal``, ``mvp`` ...) may stand in for a checkpoint.
"""

import argparse
import sys

from marl_atc.atomic_io import atomic_write_text
from marl_atc.baselines import make_policy
from marl_atc.evaluation.imitation_gap import GAP_METRICS, agreement, outcome_rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("students", nargs="+", help="checkpoints (.pt) or policy names")
    parser.add_argument("--teacher", default="mvp", help="a rule-based policy name")
    parser.add_argument("--density", type=float, default=1.0)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--hours", type=float, default=6.0, help="length of each outcome day")
    parser.add_argument("--agreement-hours", type=float, default=1.0)
    parser.add_argument("--agreement-airspaces", type=int, default=4)
    parser.add_argument("--out", default=None, help="CSV file to write")
    args = parser.parse_args()
    if args.density <= 0 or args.hours <= 0 or args.agreement_hours <= 0:
        parser.error("--density, --hours and --agreement-hours must be positive")
    try:
        teacher = make_policy(args.teacher)
        students = [make_policy(s) for s in args.students]
    except (FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    for s, path in zip(students, args.students, strict=True):
        s.name = f"{s.name} ({path})"
    rows = outcome_rows(teacher, students, args.density, args.seeds, args.hours * 3600.0)
    for row, student in zip(rows[1:], args.students, strict=True):
        agree = agreement(make_policy(args.teacher), make_policy(student), args.density,
                          args.agreement_hours, args.agreement_airspaces)
        row.update({f"agree_{k}": v for k, v in agree.as_dict().items()})
    cols = ["method", "role", "density", "runs"] + [c for c, _ in GAP_METRICS]
    cols += [f"d_{c}" for c, _ in GAP_METRICS]
    cols += sorted({k for r in rows for k in r if k.startswith("agree_")})
    lines = [",".join(cols)]
    for r in rows:
        lines.append(",".join(_fmt(r.get(c, "")) for c in cols))
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if args.out:
        atomic_write_text(args.out, text)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    s = str(v)
    return f'"{s}"' if "," in s else s


if __name__ == "__main__":
    main()
