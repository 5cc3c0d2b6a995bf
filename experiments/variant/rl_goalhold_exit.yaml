# @package _global_
# rl_goalhold_lean with the exit in sight: the 2 own exit-time features (obs.exit_time: time to
# the sector's circle flying straight on with the current and with the desired velocity) and a
# larger exit cost.  The lean policy's wrong exits at 1x are mostly long flights that leave 1-2
# grid steps off their desired heading or speed (eval/exit_causes.py): it could have been home,
# but nothing it observes says how close the boundary is.  Starts, like rl_goalhold_lean, from the
# RL checkpoint of the same seed; the new input columns start at zero (training.init_from widens
# the input layer), so the start computes the source policy exactly.  Round 7 of
# docs/variants.md.  A pure learned controller.
defaults:
  - rl_goalhold_lean
variant: rl_goalhold_exit
obs:
  exit_time: true
reward:
  exit_penalty: -50.0
