# Fig. 4 network with edge-feature attention (EdgeGraphNet, marl_atc.models.edge_net): GATv2-style
# dynamic scores and messages that see each pair's relative geometry (offsets, relative velocity,
# time to / miss distance at the closest approach, vertical separation). Schema: ModelConfig,
# whose defaults set the widths, heads, attention-score width and closest-approach horizon.
layer: edge_gat
