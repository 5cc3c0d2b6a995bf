"""How each controller's losses of separation begin (docs/variants.md round 15 §4).

Every loss of separation (a pair entering C2) is classed by the pair's geometry one decision
step before: **boundary** (horizontally inside R_C2 and exactly H_C2 apart vertically, within
1 m: one altitude step of the 100 m grid put them in), **vertical** (horizontally inside, farther
apart vertically), **horizontal** (vertically inside, horizontally outside), **both** (outside
on both) or **new** (inside on both: a pair that just spawned or changed slot).  Two
sub-counts of the boundary class (round 17): **opening** (the pair's horizontal distance grew
over the step: past its horizontal CPA) and **to level** (the aircraft that changed level moved
towards its desired altitude).

    .venv/bin/python results/beyond-teacher/los_entries.py DENSITY HOURS SEEDS CONTROLLER...
    B=results/beyond-teacher/checkpoints
    .venv/bin/python results/beyond-teacher/los_entries.py 1 6 1000,1001,1002 mvp mvp_vbuf \
        mvp_goalhold_inside mvp_goalhold_inside_vbuf $B/gat-rl_planner_ens5.pt

Prints one line per controller: the total, each class's count over the days and the two
boundary sub-counts (not part of the total).
"""

import sys

import numpy as np

from marl_atc.baselines import make_policy
from marl_atc.evaluation import day_config, fly

CLASSES = ("boundary", "vertical", "horizontal", "both", "new")
SUBCOUNTS = ("boundary opening", "boundary to level")


class EntryLog:
    """An ``on_step`` hook of :func:`~marl_atc.evaluation.fly` that classes LoS onsets."""

    def __init__(self) -> None:
        self.counts = dict.fromkeys(CLASSES + SUBCOUNTS, 0)
        self.prev: dict[str, np.ndarray] = {}

    def _pad(self, m: int) -> None:
        # the simulator's slots grew: the new slots were empty at the previous step
        grow = m - self.prev["ids"].shape[1]
        for key in self.prev.keys() - {"c2"}:       # every per-slot [B, M] array
            fill = -1 if key == "ids" else 0
            self.prev[key] = np.pad(self.prev[key], ((0, 0), (0, grow)), constant_values=fill)
        self.prev["c2"] = np.pad(self.prev["c2"], ((0, 0), (0, grow), (0, grow)))

    def __call__(self, sim, result, reward) -> None:
        now = dict(ids=sim.agent_id.copy(), x=sim.x_m.copy(), y=sim.y_m.copy(),
                   z=sim.z_m.copy(), present=sim.present.copy(), c2=sim.in_c2.copy(),
                   goal_z=sim.desired_alt_m.copy())
        if self.prev:
            if self.prev["ids"].shape[1] != now["ids"].shape[1]:
                self._pad(now["ids"].shape[1])
            p = self.prev
            same = (now["ids"] == p["ids"]) & now["present"] & p["present"]
            upper = np.triu(np.ones(now["c2"].shape[1:], bool), 1)
            onset = now["c2"] & ~p["c2"] & same[:, :, None] & same[:, None, :] & upper
            b, i, j = np.nonzero(onset)
            def horizontal_m(st):
                return np.hypot(st["x"][b, j] - st["x"][b, i], st["y"][b, j] - st["y"][b, i])

            dz = np.abs(p["z"][b, j] - p["z"][b, i])
            dh = horizontal_m(p)
            air = sim.config.airspace
            v_in, h_in = dz < air.c2_half_height_m, dh < air.c2_radius_m
            at_edge = np.abs(dz - air.c2_half_height_m) < 1.0
            # the aircraft whose level changed (i unless only j moved), towards its goal?
            mover = np.where(np.abs(now["z"][b, i] - p["z"][b, i]) > 1.0, i, j)
            to_level = (np.abs(now["z"][b, mover] - p["goal_z"][b, mover])
                        < np.abs(p["z"][b, mover] - p["goal_z"][b, mover]))
            boundary = ~v_in & h_in & at_edge
            for name, mask in (("boundary", boundary),
                               ("vertical", ~v_in & h_in & ~at_edge),
                               ("horizontal", v_in & ~h_in), ("both", ~v_in & ~h_in),
                               ("new", v_in & h_in),
                               ("boundary opening", boundary & (horizontal_m(now) > dh)),
                               ("boundary to level", boundary & to_level)):
                self.counts[name] += int(mask.sum())
        self.prev = now


def main() -> None:
    if len(sys.argv) < 5:
        sys.exit(__doc__)
    density, hours = float(sys.argv[1]), float(sys.argv[2])
    seeds = [int(s) for s in sys.argv[3].split(",")]
    print("| density | controller | LoS | " + " | ".join(CLASSES + SUBCOUNTS) + " |")
    print("|---|---|---|" + "---|" * len(CLASSES + SUBCOUNTS))
    for spec in sys.argv[4:]:
        log = EntryLog()
        fly(make_policy(spec), day_config(density, hours * 3600.0), seeds, on_step=log)
        total = sum(log.counts[k] for k in CLASSES)
        print(f"| {density:g}x | {spec.rsplit('/', 1)[-1]} | {total} | "
              + " | ".join(str(log.counts[k]) for k in CLASSES + SUBCOUNTS) + " |", flush=True)


if __name__ == "__main__":
    main()
