# @package _global_
# avoid_gat_scratch with the edge-feature attention model (model=edge_gat): every aircraft
# scores its neighbours by their geometry relative to itself (time to and miss at the closest
# approach, relative position and velocity), the failure of the paper's static GAT attention.
# No committed edge-model imitation exists, so the imitation phase runs first.
defaults:
  - avoid_gat_scratch
  - override /model: edge_gat
variant: avoid_edge
