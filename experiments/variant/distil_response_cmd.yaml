# @package _global_
# Screen (round 12, issue 28 "train for it"): DAgger from the hold rule mvp_goalhold_inside *in
# the BlueSky-like response world*, with the pending command observed (obs.command), starting
# from the shipped student rl_planner (input layer widened with zero weights).  Hypothesis: the
# student re-commands there (110 extra maneuvers per aircraft, 42 % correct exits, against MVP's
# 3.9 and 93 %) because neither its imitation data nor its RL start ever showed a command that
# takes several steps; the rule reads the command and waits for it, so its labels on the
# student's own states in that world teach the waiting that 80 RL updates under a KL anchor to a
# re-commanding start did not.  results/robustness/README.md.
defaults:
  - distil_goalhold_inside8
  - override /world: bluesky_response
variant: distil_response_cmd
training:
  init_from: results/beyond-teacher/checkpoints/gat-rl_planner_seed${seed}.pt
  imitation:
    rounds: 4
obs:
  command: true
