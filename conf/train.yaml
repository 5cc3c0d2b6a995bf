# Training job (schema: marl_atc.training.config.TrainConfig, registered as `train_schema`).
#   python train/train.py                                   # GAT, paper settings
#   python train/train.py model=gcn density=1.5 seed=3
#   python train/train.py -m model=gat,gcn density=1.0,1.5 seed=0,1,2,3,4 hydra/launcher=parallel
#   python train/train.py variant=distil_goalhold_inside8 training=grid   # a named variant
#   python train/train.py world=latency2 sim.world.noncompliant_fraction=0.05   # world options
# Every key is typed by the schema: a misspelt key or a wrong type fails at compose time.
defaults:
  - train_schema
  - model: gat
  - training: default
  - reward: paper
  - traffic: training   # or traffic=poisson_mixed (one-hour Poisson episodes, 0.5-2x density)
  - world: ideal        # or world=latency2 (command latency), world=noncompliant10
  - variant: paper      # after training: a variant may change training keys too
  - logger: csv
  - _self_

# Top-level keys, with their defaults in the schema (`python train/train.py --cfg job` shows
# every composed value): seed; device (cpu | cuda[:N] | auto); num_threads (torch threads per
# job: a sweep runs several jobs side by side); resume (continue from <run_dir>/last.pt);
# checkpoint_every (updates between last.pt writes); density (of the 24-hour evaluation day this
# run belongs to, 1.0 = 1300 flights/day, stored in the checkpoint; training traffic is the
# `traffic` group's, by default the paper's scenario).
run_dir: ${hydra:runtime.output_dir}
reward:
  # One discount factor: the task's shaping F = γΦ(s') − Φ(s) uses the learner's γ, so setting
  # training.gamma sets both (a different reward.gamma is rejected).
  gamma: ${training.gamma}

hydra:
  # Variants are looked up in conf/variant/ (the paper's and the best recipe's stages), then in
  # experiments/variant/ (the research rounds' variants, docs/variants.md): the resolver, an
  # absolute path, is defined by marl_atc.training.config.register_configs().
  searchpath:
    - file://${marl_atc.experiments_dir:}
  # Checks the config (and that run_dir holds no last.pt unless resume=true) before Hydra creates
  # the run directory: a bad start is one `error:` line, exit status 2, and no directory.
  callbacks:
    start_check:
      _target_: marl_atc.training.cli.StartCheck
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
