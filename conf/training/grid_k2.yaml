# "Beat it" variant: the grid's A2C run with the 2 nearest intruders in every observation
# (obs.n_intruders=2 is set on the command line; see results/variants/COMMANDS.md), bounded by
# wall time like grid_ppo so both variants get the same machine time.
defaults:
  - grid
max_updates: null
max_wall_time_s: 540
