"""Two-aircraft encounters as user scenarios (:mod:`marl_atc.sim.traffic.scenario`), flown by
``eval/render_encounter.py`` (still frames) and ``eval/replay.py`` (GIFs).

* ``head_on``: two aircraft at the same flight level on reciprocal headings, 60 km apart and
  400 m abeam, each wanting to keep its state; under no action they pass 400 m apart after
  ≈ 130 s (a loss of separation, not a crash: that takes 100 m).
* ``crossing``: two aircraft at the same level converging at 90° from 40 km; under no action
  they collide after ≈ 174 s.
"""

from __future__ import annotations

__all__ = ["CROSSING", "ENCOUNTERS", "HEAD_ON"]

HEAD_ON = [dict(x_m=-30_000.0, y_m=-200.0, z_m=8000.0, heading_deg=90.0, speed_mps=230.0,
                desired_alt_m=8000.0, desired_speed_mps=230.0, desired_heading_deg=90.0),
           dict(x_m=30_000.0, y_m=200.0, z_m=8000.0, heading_deg=270.0, speed_mps=230.0,
                desired_alt_m=8000.0, desired_speed_mps=230.0, desired_heading_deg=270.0)]

CROSSING = [dict(x_m=-40_000.0, y_m=0.0, z_m=8000.0, heading_deg=90.0, speed_mps=230.0,
                 desired_alt_m=8000.0, desired_speed_mps=230.0, desired_heading_deg=90.0),
            dict(x_m=0.0, y_m=-40_000.0, z_m=8000.0, heading_deg=0.0, speed_mps=230.0,
                 desired_alt_m=8000.0, desired_speed_mps=230.0, desired_heading_deg=0.0)]

#: Encounter name → its scenario (a list of aircraft dicts; copy before editing).
ENCOUNTERS = {"head_on": HEAD_ON, "crossing": CROSSING}
