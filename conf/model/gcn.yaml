# Fig. 4 network with graph-convolution layers, D^-1/2 (A+I) D^-1/2 (schema: ModelConfig).
layer: gcn
hidden_dims: [64, 128]
head_hidden_dim: 64
