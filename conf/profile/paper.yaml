# @package _global_
# The paper's sizes and schedules (SPEC §3-4, §8) for AMASS on a GPU.
profile_name: paper
data:
  synthetic:
    sequences_per_subset: 40
    seconds: 30.0
train:
  batch_size: 256
  max_steps: 1000000
  ckpt_every: 5000
  accelerator: gpu
  precision: 32-true
sampler:
  num_steps: 50
