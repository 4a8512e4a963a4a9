# @package _global_
# Seconds per stage: what tests and CI run.
profile_name: smoke
data:
  synthetic:
    sequences_per_subset: 1
    seconds: 6.0
model:
  d_model: 32
  depth: 2
  heads: 2
  ff: 64
train:
  batch_size: 8
  max_steps: 6
  ckpt_every: 2
  log_every_n_steps: 1
sampler:
  num_steps: 5
