# @package _global_
# Screen (round 11): rl_planner with a density-dependent LoS penalty: -100 per entry into another
# aircraft's C2, scaled by clip(aircraft in the sector / 12, 1, 3) (about x1.1 on a 1x day's
# busy moments, x1.7 at 2x).  Hypothesis: round 10's -200 helped at 2x and hurt at 1x, so a
# penalty that rises only with the traffic keeps the 1x figures and takes the 2x gain.
# docs/variants.md round 11.
defaults:
  - rl_planner
variant: rl_planner_losdens
reward:
  los_penalty_ref_aircraft: 12.0
