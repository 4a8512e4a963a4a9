# Sweeps as local submitit processes (a dry run of the SLURM path on one machine).
defaults:
  - submitit_local
timeout_min: 600
gpus_per_node: 0
