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
train:                 # lr and EMA sized for a short run: at the paper's lr 1e-4 and EMA 0.999, 600
  batch_size: 64       # steps left the EMA weights 57 % those of step 30 (0.999^570): models that stood
  max_steps: 1500      # still and ignored x_t, so CBG could not steer them (notes in DESIGN.md)
  lr: 1.0e-3
  ema_decay: 0.99
  ckpt_every: 250
  log_every_n_steps: 25
  normalize: true      # standardised states: on raw ones these short-trained models ignore their noise and
                       # stall (pelvis 6-8 s at 0.34x the data's; reports/studies/fidelity, docs/state.md)
  loss:                # on standardised states L_simple is ~30x its raw size and the FK terms (metres) fall
    standardised_fk_scale: 30.0   # to 4 % of it: x30 restores the paper's balance; at 1 the model skates (ASR
                                  # 0.096 vs the data's 0.006, docs/diffusion.md#losses)
adapt:                 # a short adaptation (docs/adaptation.md#training): each adaptor in under a minute on 2 cores
  lr: 1.0e-3           # as the cpu pretraining: a short run at the paper's 1e-4 barely moves
  ema_decay: 0.99
  batch: {action: 16, target: 32}      # the paper's target batch is 256
  steps: {action: 500, target: 500}
  ckpt_every: 200
sampler:
  num_steps: 50        # the paper's K for evaluation (at K = 10 the same models keep 0.7x the data's speed)
study:                 # small study sets: both videos stages in ~2-3 min on 2 cores (docs/study.md)
  realism: {pairs_per_baseline: 2, num_frames: 60}
  impulses: {pairs_per_impulse: 1, num_frames: 45}
  render: {width: 320, height: 180}
eval:                  # moderate protocols: all models x 3 protocols in a few minutes on 2 cores
  batch_size: 64       # (steps: sampler.num_steps above)
  ard: {max_poses: 20000}
  realism: {subsets: {HumanEva: 16, SFU: 32}, num_frames: 240}
  impulses: {subsets: {SFU: 15}, num_frames: 90}
  cbg: {subsets: {SFU: 8}, num_frames: 90}
  cbg_weights: {models: [incontext_15f]}   # AdaLN's CBG: evaluate@cbg (the time budget of a fresh dvc repro)
  cbg_long: {models: [incontext_15f]}
  action: {per_label: 4}
  target: {subsets: {SFU: 8}}
