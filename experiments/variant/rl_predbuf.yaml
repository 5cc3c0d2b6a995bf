# @package _global_
# Screen (round 16, issue 27): 80 PPO updates from the shipped student rl_planner of the same
# seed, with the predicted-intrusion cost measured in a C2 box 200 m higher (reward.
# predicted_buffer_z_m: the buffer of the mvp_vbuf rule, put in the reward instead of the
# controller).  Hypothesis: the students' gap to the buffered rules is their steps into pairs
# exactly H_C2 apart (round 15, results/beyond-teacher/los_entries.py); RL did not learn to avoid
# them from the loss of separation alone (rl_vedge: a rare one-step event), but a cost paid every
# step while a converging pair is predicted at that edge is dense, so 80 updates teach the
# student to resolve those pairs early, as mvp_vbuf does.
defaults:
  - rl_planner
variant: rl_predbuf
training:
  init_from: results/beyond-teacher/checkpoints/gat-rl_planner_seed${seed}.pt
  max_updates: 80
reward:
  predicted_buffer_z_m: 200.0
