# Sweeps on a SLURM cluster: `python pipelines/pretrain.py -m hydra/launcher=slurm ...`
# (needs `pip install -e .[slurm]`). One GPU job per sweep point; edit partition/account for your site.
defaults:
  - submitit_slurm
timeout_min: 4320
gpus_per_node: 1
tasks_per_node: 1
cpus_per_task: 8
mem_gb: 64
nodes: 1
partition: null
array_parallelism: 16
