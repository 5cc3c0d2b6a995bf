# @package reward
# The paper's reward (eq. 6-9): RewardConfig's defaults (marl_atc.task.config; docs/model.md §5),
# safety terms off, so nothing is restated here.  `reward=safety` selects the conflict-averse
# alternative.  The discount of the shaping term is training.gamma (conf/train.yaml).
