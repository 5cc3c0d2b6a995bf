# @package _global_
# Screen (round 12, issue 28 "train for it"): the RL stage of rl_planner_response_cmd (80 PPO
# updates in the BlueSky-like response world, the pending command observed), started from the
# student distilled in that world over twelve DAgger rounds (distil_response_cmd12: 6.6 extra
# maneuvers per aircraft and 91 % correct exits there, against the shipped student's 117 and
# 38 %; 89.0 % solved against MVP's 89.4 %).  Hypothesis: RL from a start that already waits
# for its commands buys the separation (as RL after distillation did in the ideal world, +1.4 to +2.6 points) without
# bringing the re-commanding back, since the KL anchor now holds a start that does not
# re-command.  The checkpoint it starts from is not tracked: results/robustness/COMMANDS.md
# regenerates it.
defaults:
  - rl_planner_response_cmd
variant: rl_response_cmd
training:
  init_from: results/robustness/checkpoints/gat-distil_response_cmd12_seed${seed}.pt
