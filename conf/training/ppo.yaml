# Clipped PPO on the same data layout (not the paper's algorithm); its epochs, minibatches and
# clip range are the schema's defaults (TrainingConfig: 4 x 4, epsilon 0.2).
algorithm: ppo
