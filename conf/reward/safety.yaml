# @package reward
# A conflict-averse reward (schema: marl_atc.task.config.RewardConfig), tuned with the reward
# ranking check (eval/reward_ranking.py) so that MVP scores clearly above nominal, and nominal
# above noop and above a conflict-free policy that never reaches its goal, at 1x and 1.5x.
# The paper's goal terms (+1 per step at the goal, potential shaping k = 0.1, b = 1: the
# RewardConfig defaults, not restated) stay;
# the safety terms below dwarf them and are paid by both aircraft of a pair, the uncontrollable
# one included.
# conflict_penalty keeps its default: per step in C2 while controllable (instead of the goal reward)
crash_penalty: -500.0        # five LoS
los_penalty: -100.0          # once per entry into another aircraft's C2 (about 100 goal steps)
intrusion_penalty: -10.0     # per step x intrusion depth 1 - max(d_h/R_C2, d_z/H_C2)
predicted_penalty: -3.0      # per step x depth of the deepest predicted C2 intrusion (CPA, 300 s)
