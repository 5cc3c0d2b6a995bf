# SLURM cluster via hydra-submitit-launcher: `pip install -e .[slurm]`, then
#   python train/train.py -m hydra/launcher=slurm model=gat,gcn density=1.0,1.5 seed=0,1,2,3,4
# Adjust partition/time to the cluster; one CPU per job matches num_threads=1.
defaults:
  - submitit_slurm
timeout_min: 720
cpus_per_task: 1
mem_gb: 4
nodes: 1
tasks_per_node: 1
partition: null
array_parallelism: 20
