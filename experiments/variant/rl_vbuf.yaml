# @package _global_
# Screen (round 15, issue 27): 80 PPO updates under reward=safety, KL-anchored to its start,
# from distil_vbuf of the same seed (the RL stage of rl_planner, half its length: the screens'
# budget).  The checkpoint it starts from is not tracked: results/beyond-teacher/COMMANDS.md
# regenerates it.
defaults:
  - rl_planner
variant: rl_vbuf
training:
  init_from: results/beyond-teacher/checkpoints/gat-distil_vbuf_seed${seed}.pt
  max_updates: 80
