# Sweeps as parallel local processes (joblib): the default launcher (conf/config.yaml).
# Its keys live here, not in config.yaml, so `hydra/launcher=local|slurm` compose without them.
defaults:
  - joblib
n_jobs: 2          # parallel sweep jobs on this machine
