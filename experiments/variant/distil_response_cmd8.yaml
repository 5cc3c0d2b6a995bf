# @package _global_
# Screen (round 12, issue 28): four more DAgger rounds of distil_response_cmd, from its own
# result (the first four rounds left the student at 79 % solved in the response world against
# the rule's 90 %; each DAgger call aggregates its own rounds, so this is rounds 5-8 on fresh
# states of the improved student).  The checkpoint it starts from is not tracked:
# results/robustness/COMMANDS.md regenerates it.
defaults:
  - distil_response_cmd
variant: distil_response_cmd8
training:
  init_from: results/robustness/checkpoints/gat-distil_response_cmd_seed${seed}.pt
