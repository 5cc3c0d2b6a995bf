# @package _global_
# RL fine-tuning of the dagger_cpa6 actor on denser training traffic (<= 20 aircraft at once,
# 60 per episode) under ft_cp10's reward.  Use with training=grid.
variant: dagger_cpa6_rl_dense
training:
  init_from: results/variants/checkpoints/${model.layer}-dagger_cpa6_seed${seed}.pt
  max_updates: 3000
  critic_warmup_updates: 300
  lr_actor: 1.0e-4
sim:
  traffic:
    max_concurrent: 20
    max_total: 60
obs:
  n_intruders: 6
  intruder_features: cpa
reward:
  conflict_penalty: -10.0
  c1_potential: goal
