# @package _global_
# A laptop CPU: a small model trained for minutes on the embedded data.
profile_name: cpu
data:
  synthetic:
    sizes: cpu
model:
  d_model: 128
  depth: 4
  heads: 4
  ff: 512
train:
  batch_size: 64
  max_steps: 600
  ckpt_every: 200
  log_every_n_steps: 25
sampler:
  num_steps: 10
eval:                  # moderate protocols: all models x 3 protocols in a few minutes on 2 cores
  batch_size: 64       # (steps: sampler.num_steps above)
  ard: {max_poses: 20000}
  realism: {subsets: {HumanEva: 16, SFU: 32}, num_frames: 240}
  impulses: {subsets: {SFU: 15}, num_frames: 90}
  cbg: {subsets: {SFU: 8}, num_frames: 90}
