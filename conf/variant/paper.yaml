# @package _global_
# The paper's setup: K = 0 (the bare 8-tuple), docs/model.md §5 reward, no imitation phase.
# It sets nothing: `variant: paper` is the schema's default (every other variant names itself).
