# @package _global_
# The paper's sizes and schedules (docs/models.md, docs/diffusion.md, §8) for AMASS on a GPU.
profile_name: paper
baselines:             # the baselines' windows and latent size here (conf/model/{dip,dart}.yaml read them)
  dip: {history: 20, future: 40}     # the paper's DiP: M = 20, N = 40
  dart: {latent_dim: 128}
data:
  synthetic:
    sizes: cpu
train:
  batch_size: 256
  max_steps: 1000000
  ckpt_every: 5000
  accelerator: gpu
  precision: 32-true
sampler:
  num_steps: 50
eval:                  # docs/evaluation.md exactly (the defaults of conf/eval/default.yaml, stated here)
  num_steps: 50
  batch_size: 256
  ard: {max_poses: 200000}
  realism: {subsets: {HumanEva: 80, SFU: 160}, num_frames: 240}
  impulses: {subsets: {SFU: 45}, names: [left_kick, right_kick, run_forward, flip_back, roll_forward], num_frames: 90}
  cbg: {subsets: {SFU: 45}, directions_deg: [0, 90, 180, 270], speeds: [1.0, 4.0], num_frames: 90}
classifier:            # the R-precision classifier (4 layers, as the paper's)
  steps: 4000
  d_model: 256
  depth: 4
  heads: 8
  ff: 512
