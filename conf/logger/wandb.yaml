# TorchRL WandbLogger; needs `pip install -e .[wandb]` (wandb_mode: online | offline | disabled).
backend: wandb
