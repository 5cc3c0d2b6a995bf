# TorchRL TensorboardLogger under <run_dir>/<exp_name>; needs `pip install -e .[tensorboard]`.
backend: tensorboard
