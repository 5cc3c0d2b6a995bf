# @package _global_
# Fine-tune the paper-grid policy (K = 0) under a 10x conflict penalty, with the goal term of Φ
# kept while a neighbour is in C1 (the specification's Φ = 0 there pays for approaching traffic).
# Use with training=grid.  Result: no gain in conflicts solved (results/variants/).
variant: ft_cp10
training:
  init_from: results/paper-grid/checkpoints/${model.layer}_seed${seed}.pt
  max_updates: 2500
reward:
  conflict_penalty: -10.0
  c1_potential: goal
