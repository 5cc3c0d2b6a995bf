# "Beat it" variant: clipped PPO (4 epochs × 4 minibatches per batch) on the grid's batch shape
# and learning rates, bounded by wall time (it costs ≈ 4× an A2C update).
defaults:
  - grid
algorithm: ppo
max_updates: null
max_wall_time_s: 540
