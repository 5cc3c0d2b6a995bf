# @package _global_
# Screen (round 18, issue 27): rl_predbuf30_long2 run 80 updates longer on denser traffic
# (one-hour episodes whose density is drawn in [1x, 3x] instead of [0.5x, 2x]), from the
# rl_predbuf30_long2 checkpoint of the same seed.  Hypothesis: the learned row is level with
# mvp_vbuf at 1x and 1.7-2.8 points behind it at 2x-3x, so the remaining gap lives in dense
# traffic, which the 0.5x-2x episodes rarely show; under the buffered cost (unlike round 10's
# unbuffered rl_planner_dense) more dense experience buys 2x-3x separation without losing 1x.
defaults:
  - rl_predbuf30
variant: rl_predbuf30_dense
training:
  init_from: results/beyond-teacher/checkpoints/gat-rl_predbuf30_long2_seed${seed}.pt
sim:
  traffic:
    density: 1.0
    density_max: 3.0
