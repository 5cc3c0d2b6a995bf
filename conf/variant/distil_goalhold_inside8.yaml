# @package _global_
# Best recipe, stage 1 (with training=grid): DAgger from mvp_goalhold_inside, imitation only.
variant: distil_goalhold_inside8
training:
  max_updates: 1              # one critic-only RL update: the actor is the imitation result
  critic_warmup_updates: 1
  imitation:
    expert: mvp_goalhold_inside
    rounds: 8
    steps_per_round: 720
    epochs: 6
    traffic: poisson          # 2x Poisson days of 2 hours, other seeds than any evaluation
    density: 2.0
    episode_s: 7200.0
    n_airspaces: 8
    avoidance_weight: 3.0     # samples where the teacher's action differs from nominal
obs:
  n_intruders: 6
  intruder_features: cpa_goal_body
  summary: true
  exit_time: true
