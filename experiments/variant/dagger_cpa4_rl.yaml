# @package _global_
# RL (A2C) fine-tuning of the dagger_cpa4 actor under ft_cp10's reward: 300 critic-only updates,
# then 2700 with actor lr 1e-4.  Use with training=grid.
variant: dagger_cpa4_rl
training:
  init_from: results/variants/checkpoints/${model.layer}-dagger_cpa4_seed${seed}.pt
  max_updates: 3000
  critic_warmup_updates: 300
  lr_actor: 1.0e-4
obs:
  n_intruders: 4
  intruder_features: cpa
reward:
  conflict_penalty: -10.0
  c1_potential: goal
