# Local parallel sweep with hydra-joblib-launcher (installed with the package):
#   python train/train.py -m hydra/launcher=parallel model=gat,gcn seed=0,1
# Each job sets torch threads to num_threads (default 1), so n_jobs ~ CPU cores.
defaults:
  - joblib
n_jobs: 2
backend: loky
