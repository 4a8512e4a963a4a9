# @package _global_
# A laptop CPU: a small model trained for minutes on the embedded data.
profile_name: cpu
data:
  synthetic:
    sequences_per_subset: 12
    seconds: 24.0
model:
  d_model: 128
  depth: 4
  heads: 4
  ff: 512
train:
  batch_size: 64
  max_steps: 3000
  ckpt_every: 500
  log_every_n_steps: 25
sampler:
  num_steps: 10
