# @package _global_
# Seconds per stage: what tests and CI run.
profile_name: smoke
baselines:             # the baselines' windows and latent size here (conf/model/{dip,dart}.yaml read them)
  dip: {history: 4, future: 10}
  dart: {latent_dim: 16}
data:
  synthetic:
    sizes: smoke
model:
  d_model: 32
  depth: 2
  heads: 2
  ff: 64
train:
  normalize: true      # as the cpu profile
  batch_size: 8
  max_steps: 6
  ckpt_every: 2
  log_every_n_steps: 1
  validation: {every: 3, windows: 8, batch_size: 4}
adapt:
  batch: {action: 4, target: 4}
  steps: {action: 4, target: 4}
  ckpt_every: 2
  log_every_n_steps: 1
sampler:
  num_steps: 5
eval:                  # tiny protocols: seconds on CPU (counts are capped by what the data hold)
  num_steps: 2
  batch_size: 64
  ard: {max_poses: 2000}
  realism: {subsets: {HumanEva: 2, SFU: 2}, num_frames: 30}
  impulses: {subsets: {SFU: 2}, names: [left_kick, run_forward], num_frames: 30}
  cbg: {subsets: {SFU: 1}, directions_deg: [0, 180], speeds: [1.0], num_frames: 36}
  action: {per_label: 1, num_frames: 30, sweep_gammas: [0.0, 1.0]}
  target: {subsets: {SFU: 1}, directions_deg: [0, 90], distances: [1.0], num_frames: 30}
diagnostics:           # tiny diagnostics (conf/diagnostics/default.yaml)
  cbg_weights: {num_steps: [2], w_move: [0.0, 50.0]}
  cbg_long: {num_frames: 45, window_frames: 10}
  fidelity: {num_frames: 45, sweep_steps: [2], spacing_steps: 2, temperatures: [{temperature: 2.0, temperature_from_t: 25}]}
  real_seeds: {clips: [bvh/deep-motion-editing_example.bvh, missing.bvh]}
study:                 # seconds: tests
  realism: {pairs_per_baseline: 2, num_frames: 12}
  impulses: {pairs_per_impulse: 1, num_frames: 12}
  render: {width: 160, height: 90}
classifier:            # seconds: tests
  steps: 4
  batch_size: 8
  d_model: 16
  depth: 1
  heads: 2
  ff: 32
