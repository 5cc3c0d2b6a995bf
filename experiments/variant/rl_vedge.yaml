# @package _global_
# Screen (round 15, issue 27): 80 PPO updates from the shipped student rl_planner of the same
# seed, with the vertical-edge clearances observed (obs.vertical_edge: the clearance above and
# below, in altitude steps, before the C2 box of an intruder horizontally inside R_C2; the input
# layer widened with zero weights, so it starts as rl_planner).  Hypothesis: 20 of the
# ensemble's 66 losses of separation on 2x validation days (and 2 of 13 at 1x) begin with one
# altitude step into a pair exactly H_C2 apart (results/beyond-teacher/los_entries.py); the
# intruder features carry that geometry only for the K shown and scaled by the C1 size, so RL
# has not learned to avoid the step; with the clearance in view it does, and the student
# closes on the buffered rules.
defaults:
  - rl_planner
variant: rl_vedge
training:
  init_from: results/beyond-teacher/checkpoints/gat-rl_planner_seed${seed}.pt
  max_updates: 80
obs:
  vertical_edge: true
