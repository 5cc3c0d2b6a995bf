# Fig. 4 network with graph-convolution layers, D^-1/2 (A+I) D^-1/2 (schema: ModelConfig; the
# widths are its defaults).
layer: gcn
