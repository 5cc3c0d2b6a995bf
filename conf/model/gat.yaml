# Fig. 4 network with graph-attention layers (schema: marl_atc.models.ModelConfig).
layer: gat
hidden_dims: [64, 128]
head_hidden_dim: 64
gat_heads: 4
gat_negative_slope: 0.2
