# @package _global_
# Screen (round 12, issue 28): DAgger rounds 9-12 in the response world, from distil_response_cmd8
# (each call aggregates its own four rounds on fresh states of the improved student; % solved
# there went 79.4 -> 87.5 from 4 to 8 rounds).  The checkpoint it starts from is not tracked:
# results/robustness/COMMANDS.md regenerates it.
defaults:
  - distil_response_cmd
variant: distil_response_cmd12
training:
  init_from: results/robustness/checkpoints/gat-distil_response_cmd8_seed${seed}.pt
