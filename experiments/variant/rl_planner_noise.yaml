# @package _global_
# Screen (issue 28 "train for it", surveillance noise): the shipped student rl_planner, 80 more
# PPO updates with its intruders observed through the radar-like noise of the robustness
# table's noise500 column (σ 500 m per horizontal axis, 30 m altitude, 8 m/s per velocity
# component, 10 % of the broadcasts missed).  Hypothesis: under noise the learned row falls
# behind MVP (screen 2: -4.0 points at 1x, -9.9 at 2x with noise500, where MVP gains, as noise
# widens its resolutions) because it never saw an erroneous picture in training; RL under that
# picture teaches it margins, at little cost in the ideal world.  The evaluation replaces these
# noise settings by its own `surveillance.*` (ideal: the truth).  docs/variants.md round 14.
defaults:
  - rl_planner_response
  - override /world: ideal
variant: rl_planner_noise
obs:
  noise_pos_m: 500.0
  noise_alt_m: 30.0
  noise_vel_mps: 8.0
  dropout: 0.1
