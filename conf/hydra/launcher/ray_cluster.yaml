# Ray via hydra-ray-launcher: `pip install -e .[ray]` (pins cloudpickle<3), then
#   python train/train.py -m hydra/launcher=ray_cluster model=gat,gcn seed=0,1
# Connects to a running cluster (`ray start --head`); set address: null for a local one.
defaults:
  - ray
ray:
  init:
    address: auto
  remote:
    num_cpus: 1
