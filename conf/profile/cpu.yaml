# @package _global_
# A laptop CPU: a small model trained for minutes on the embedded data.
profile_name: cpu
baselines:             # the baselines' windows and latent size here (conf/model/{dip,dart}.yaml read them)
  dip: {history: 10, future: 20}
  dart: {latent_dim: 64}
data:
  synthetic:
    sizes: cpu
model:
  d_model: 128
  depth: 4
  heads: 4
  ff: 512
train:                 # lr and EMA sized for a short run: the paper's lr 1e-4 and EMA 0.999 are sized for
  batch_size: 64       # 1 M steps; over a short run their EMA weights stay close to the initial ones
  max_steps: 1500      # (DESIGN.md, "Short-run training on the cpu profile"; docs/diffusion.md)
  lr: 1.0e-3
  ema_decay: 0.99
  ckpt_every: 500      # the fidelity study's training-budget rows: steps 500 and 1000 (train.keep_steps)
  log_every_n_steps: 25
  validation: {every: 100, windows: 256}   # the held-out loss curve every 100 steps
  normalize: true      # diffuse standardised states: on raw ones these short-trained models ignore their
                       # noise and stall (docs/state.md#normalization; reports/diagnostics/fidelity)
  loss:                # standardising inflates L_simple against the FK terms (metres): this factor on
    standardised_fk_scale: 30.0   # both FK terms restores the paper's balance between them; unscaled (1)
                                  # the model skates (docs/diffusion.md#losses)
adapt:                 # a short adaptation, sized for a laptop CPU (docs/adaptation.md#training)
  lr: 1.0e-3           # as the cpu pretraining: a short run at the paper's 1e-4 barely moves
  ema_decay: 0.99
  batch: {action: 16, target: 32}      # the paper's target batch is 256
  steps: {action: 500, target: 500}
  ckpt_every: 200
sampler:
  num_steps: 50        # K, denoising steps per segment: the paper's for evaluation (docs/diffusion.md#sampling)
study:                 # small study sets, sized for a laptop CPU (docs/study.md#sizes-per-profile)
  realism: {pairs_per_baseline: 2, num_frames: 60}
  impulses: {pairs_per_impulse: 1, num_frames: 45}
  render: {width: 320, height: 180}
eval:                  # moderate protocols, sized for a laptop CPU (docs/evaluation.md#counts-per-profile)
  batch_size: 64       # (steps: sampler.num_steps above)
  ard: {max_poses: 20000}
  realism: {subsets: {HumanEva: 16, SFU: 32}, num_frames: 240}
  impulses: {subsets: {SFU: 15}, num_frames: 90}
  cbg: {subsets: {SFU: 8}, num_frames: 90}
  action: {per_label: 4}
  target: {subsets: {SFU: 8}}
diagnostics:           # (conf/diagnostics/default.yaml)
  cbg_weights: {models: [incontext_15f]}   # AdaLN's CBG: evaluate@cbg (the time budget of a fresh dvc repro)
  cbg_long: {models: [incontext_15f]}
