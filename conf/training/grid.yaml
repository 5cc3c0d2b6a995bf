# The budget-limited grid run of results/paper-grid: the quick batch shape (B=8, T=8), the
# actor learning rate that learns within minutes on a 2-core machine (1e-3; the paper-faithful
# 3e-4 of `training=default` needs the full 5000-episode budget, ~1 h of one core per run), and a
# fixed number of updates so the result does not depend on machine load.
defaults:
  - quick
lr_actor: 1.0e-3
max_updates: 5000
