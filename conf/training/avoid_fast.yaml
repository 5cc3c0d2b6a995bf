# The learned-avoidance RL recipe (training=avoid_ppo) batched for throughput, so that a run
# can afford the ≥ 10 M aircraft-steps per training seed of issue 17:
#   train/train.py variant=avoid_gat_free training=avoid_fast
# The losses, learning rates, reward scale, KL anchor, traffic, observation and warm start are
# the variant's; what changes is how the work is batched (`benchmarks/run.py --only avoidance`
# measures both, docs/performance.md):
# * 128 airspaces per batch instead of 16: the core, the observation and the policy run
#   vectorised over airspaces, so one step of 128 costs far less than eight steps of 16
#   (measured: 64 airspaces give ≈ 15 % fewer aircraft-steps/s, 256 no more);
# * 64 slots per airspace instead of poisson_mixed's default 128: every per-slot array, the
#   [M, M] adjacencies the env emits and the action sampling shrink (2-4x).  Traffic only
#   differs where more than 62 aircraft are present at once (a pair that finds no free slot
#   waits); the most seen was 55, in 384 one-hour poisson_mixed episodes under random actions;
# * one PPO epoch of 8 minibatches (512 airspace-steps each: the committed recipe's whole batch)
#   instead of 4 epochs x 8: each sample is used once, by 8 clipped gradient steps per batch.
#   250 updates make 2 000 gradient steps on ≥ 10 M aircraft-steps (the committed 60 updates:
#   1 440 actor steps on 30 720 airspace-steps, each sample reused 4 times);
# * the critic warm-up and the safety-evaluation period count updates, which are 8x larger:
#   2 warm-up updates hold about as many samples as the committed 15.
defaults:
  - avoid_ppo
n_airspaces: 128
max_slots: 64
ppo_epochs: 1
critic_warmup_updates: 2
# ≥ 10 M aircraft-steps (4 096 airspace-steps of 10-15 aircraft each per update)
max_updates: 250
safety_eval:
  every: 25
