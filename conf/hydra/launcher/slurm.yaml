# Submitit on a Slurm cluster: python experiments/compare.py -m hydra/launcher=slurm seed='range(10)'
# Adjust partition/account/time to your cluster (hydra.launcher.partition=...).
defaults:
  - submitit_slurm
  - _self_
timeout_min: 60
cpus_per_task: 2
mem_gb: 8
tasks_per_node: 1
nodes: 1
partition: null
array_parallelism: 32
