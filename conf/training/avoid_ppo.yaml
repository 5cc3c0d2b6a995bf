# RL for conflict avoidance (variant=rl_goalhold_inside16m, the avoid_*/rl_* experiments): clipped
# PPO, several epochs per batch, many airspaces of Poisson traffic per batch, fine-tuning a
# policy imitated from MVP (small actor lr, a critic-only warm-up, a KL anchor to the imitated
# policy), a wall-time budget, and the periodic safety evaluation that shows whether a run is
# learning to avoid (safety/* scalars: LoS/h, % solved, correct exits on seeds the final
# evaluation never uses).
# The batch shape (16 airspaces x 32 steps), the 4 PPO epochs and the critic's learning rate are
# the schema's defaults (TrainingConfig).
algorithm: ppo
ppo_minibatches: 8
clip_epsilon: 0.1
lr_actor: 3.0e-5
entropy_coef: 0.001
# The safety reward's costs (-100 per LoS, -500 per crash) scaled to a critic-friendly range.
reward_scale: 0.1
critic_warmup_updates: 15
anchor_kl_coef: 0.5
episodes: 1000000
# A fixed number of updates (not a wall-time cap), so a run's result does not depend on the
# machine's load: ~15 min of one core for GAT on dense Poisson traffic (45 RL updates after
# 15 critic-only ones).
max_updates: 60
# The safety evaluation every 30 updates flies SafetyEvalConfig's default: 2 seeds of one hour at 1x.
safety_eval:
  every: 30
