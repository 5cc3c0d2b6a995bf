# Training job (schema: marl_atc.configs.TrainConfig, registered as `train_schema`).
#   python train/train.py                                   # GAT, paper settings
#   python train/train.py model=gcn density=1.5 seed=3
#   python train/train.py -m model=gat,gcn density=1.0,1.5 seed=0,1,2,3,4 hydra/launcher=joblib
#   python train/train.py variant=cpa_dagger training=grid      # a named "beat it" variant
# Every key is typed by the schema: a misspelt key or a wrong type fails at compose time.
defaults:
  - train_schema
  - model: gat
  - training: default
  - variant: paper      # after training: a variant may change training keys too
  - logger: csv
  - _self_

seed: 0
device: cpu            # cpu | cuda[:N] | auto
num_threads: 1         # torch threads per job (a sweep runs several jobs side by side)
resume: false          # continue from <run_dir>/last.pt
checkpoint_every: 10   # updates between last.pt writes
# Density of the 24-hour evaluation day this run belongs to (1.0 = 1300 flights/day).  Training
# traffic is always the paper's §V.C training scenario; the value is stored in the checkpoint.
density: 1.0
run_dir: ${hydra:runtime.output_dir}

sim:
  traffic:
    mode: training
    density: ${density}

hydra:
  job:
    chdir: false
    config:
      override_dirname:
        # Keys that do not change the experiment stay out of sweep directory names, so that
        # re-running a sweep with resume=true lands in the same directories.
        exclude_keys: [resume, device, num_threads, logger, logger.progress_bar, hydra/launcher]
  run:
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/paper-grid
    subdir: ${hydra.job.override_dirname}
