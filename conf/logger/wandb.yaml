# TorchRL WandbLogger; needs `pip install -e .[wandb]` (wandb_mode: online | offline | disabled).
backend: wandb
exp_name: train
project: marl_atc
wandb_mode: online
progress_bar: true
