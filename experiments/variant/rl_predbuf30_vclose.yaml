# @package _global_
# Screen (round 18, issue 27): rl_predbuf30_long2 run 80 updates longer with a cost on the
# step itself: -30 once per step whose own altitude change closes on a neighbour horizontally
# inside R_C2 and within H_C2 + 100 m vertically (reward.vertical_closing_penalty), from the
# rl_predbuf30_long2 checkpoint of the same seed.  Hypothesis: the students' edge steps (back
# to their level over a neighbour exactly H_C2 away, mostly once the pair opens: round 17 §1)
# are priced only by the LoS penalty of the last step, which a greedy policy meets rarely;
# pricing every closing step into the buffered box, the harmless one before it included, gives
# RL a frequent signal on the same states without the predicted cost's pull on opening pairs.
defaults:
  - rl_predbuf30
variant: rl_predbuf30_vclose
training:
  init_from: results/beyond-teacher/checkpoints/gat-rl_predbuf30_long2_seed${seed}.pt
reward:
  vertical_closing_penalty: -30.0
