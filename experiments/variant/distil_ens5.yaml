# @package _global_
# Screen (round 13): distil the ensemble of the five rl_planner training seeds
# (gat-rl_planner_ens5.pt, the mean of their logits; docs/variants.md round 13 §2) back into one
# network: DAgger with the ensemble's greedy actions as labels on the student's own states,
# from rl_planner of the same seed, 4 rounds of the distil_planner recipe (2x Poisson data).
# The ensemble beat its members at 1.5x-3x on validation days; a single network at a
# network's cost that keeps part of that is the cheaper row.  Run with training=grid.
defaults:
  - distil_planner
variant: distil_ens5
training:
  init_from: results/beyond-teacher/checkpoints/gat-rl_planner_seed${seed}.pt
  imitation:
    expert: results/beyond-teacher/checkpoints/gat-rl_planner_ens5.pt
    override_weight: 1.0
