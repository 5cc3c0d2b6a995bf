# @package _global_
# Screen (round 11, issue 28 "train for it"): the shipped student rl_planner, 80 more PPO
# updates in the BlueSky-like response world (speed, climb and turn at BlueSky's measured
# rates; conf/world/bluesky_response.yaml).  Hypothesis: in that world the student re-commands
# every step (117 extra maneuvers per aircraft on validation days, against 3.9 for MVP) because
# it never met a command that takes more than a step; RL there, with the maneuver cost, teaches
# it to wait for the aircraft.  docs/variants.md round 11.
defaults:
  - rl_planner
  - override /world: bluesky_response
variant: rl_planner_response
training:
  init_from: results/beyond-teacher/checkpoints/gat-rl_planner_seed${seed}.pt
  max_updates: 80
