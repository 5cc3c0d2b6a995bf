"""How fast BlueSky answers one of our commands: one B744 at 8 000 m and 230 m/s TAS, heading
90°, BlueSky 1.1.1 at a 0.5 s step.  Prints the time each one-grid-step command (+100 m, +5°,
+5 m/s TAS) and a 600 m climb take to finish, and the peak climb and turn rates
(docs/bluesky.md, "What transfers and what does not").  Needs the ``bluesky`` extra.

    python eval/bluesky_probe.py
"""

import numpy as np

from marl_atc.evaluation.bluesky_export import tas_to_cas
from marl_atc.evaluation.bluesky_loop import BlueSkyFlight

START_ALT_M, START_TAS_MPS, DT_S = 8000.0, 230.0, 0.5


def main() -> None:
    flight = BlueSkyFlight(sim_dt_s=DT_S)
    bs = flight.bs
    tr = bs.traf

    def create() -> None:
        flight.reset()
        tr.cre(["AC00000"], "B744", np.array([0.0]), np.array([0.0]), np.array([90.0]),
               np.array([START_ALT_M]), tas_to_cas(np.array([START_TAS_MPS]),
                                                   np.array([START_ALT_M])))

    def time_to(command, done, t_max_s: float = 120.0) -> float:
        create()
        command(np.array([0]))
        t = 0.0
        while t < t_max_s:
            bs.sim.step()
            t += DT_S
            if done():
                return t
        return float("nan")

    ap = tr.ap
    results = {
        "climb 100 m (to within 1 m)": time_to(
            lambda i: ap.selaltcmd(i, np.array([START_ALT_M + 100.0])),
            lambda: abs(tr.alt[0] - START_ALT_M - 100.0) < 1.0),
        "climb 600 m (to within 1 m)": time_to(
            lambda i: ap.selaltcmd(i, np.array([START_ALT_M + 600.0])),
            lambda: abs(tr.alt[0] - START_ALT_M - 600.0) < 1.0),
        "turn 5 deg (to within 0.1 deg)": time_to(
            lambda i: ap.selhdgcmd(i, np.array([95.0])), lambda: abs(tr.hdg[0] - 95.0) < 0.1),
        "speed +5 m/s TAS (to within 0.1 m/s)": time_to(
            lambda i: ap.selspdcmd(i, tas_to_cas(np.array([START_TAS_MPS + 5.0]), tr.alt[i])),
            lambda: abs(tr.tas[0] - START_TAS_MPS - 5.0) < 0.1),
    }
    for name, t in results.items():
        print(f"{name}: {t:.1f} s")
    create()
    ap.selaltcmd(np.array([0]), np.array([START_ALT_M + 1000.0]))
    climb = []
    for _ in range(20):
        bs.sim.step()
        climb.append(float(tr.vs[0]))
    ap.selhdgcmd(np.array([0]), np.array([180.0]))
    h0 = float(tr.hdg[0])
    for _ in range(20):
        bs.sim.step()
    turn_dps = (float(tr.hdg[0]) - h0) / (20 * DT_S)
    print(f"climb rate: {max(climb):.2f} m/s; turn rate: {turn_dps:.2f} deg/s")


if __name__ == "__main__":
    main()
