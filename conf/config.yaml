# Root Hydra config composed by every entry point in pipelines/. Groups state their own values;
# profiles (conf/profile/) override sizes only. Paths are relative to the repository root.
defaults:
  - data: default
  - bvh: default
  - body: mannequin
  - model: incontext
  - diffusion: ddpm
  - train: default
  - sampler: ddpm
  - eval: default
  - diagnostics: default
  - study: default
  - tracking: mlflow
  - profile: cpu
  - _self_
  - override hydra/launcher: parallel   # joblib, 2 jobs (conf/hydra/launcher/parallel.yaml)

seed: 0
device: cpu          # cpu | cuda | cuda:N
experiment: primal   # MLflow experiment name
run_name: ${hydra:job.name}

hydra:
  job:
    chdir: false
  callbacks:
    mlflow_sweep:
      _target_: primal.stages.sweep_callback.MlflowSweepCallback
  run:
    dir: outputs/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
