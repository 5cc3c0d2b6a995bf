# @package _global_
# Screen (round 11, issue 28 "train for it"): rl_planner_response with the pending-command
# observation (obs.command: the altitude, speed and heading command minus the state), the input
# layer widened with zero weights from the shipped student (training.init_from), so training
# starts from exactly that policy.  Hypothesis: the student re-commands in the response world
# because it cannot see a command in progress.  results/robustness/README.md.
defaults:
  - rl_planner_response
variant: rl_planner_response_cmd
obs:
  command: true
