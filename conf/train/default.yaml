# Pretraining (docs/diffusion.md). Profiles set the sizes; hardware keys go straight to Lightning's Trainer.
# Each key is a field of primal.stages.pretraining.TrainSettings (a new key needs its field there).
lr: 1.0e-4
lr_schedule: constant        # constant (the paper) | cosine: from lr down to lr x lr_min_ratio at max_steps
lr_min_ratio: 0.0
adam_betas: [0.9, 0.999]
weight_decay: 0.01
batch_size: 256
max_steps: 1000000
ckpt_every: 5000             # steps between checkpoints (each an exact resume point)
ema_decay: 0.999
ema_start_frac: 0.05
loss: {fk: 1.0, fkv: 1.0, standardised_fk_scale: 1.0, foot_contact: 0.0, contact_speed: 0.005}   # (primal.train.losses.LossWeights)
normalize: false             # diffuse per-channel standardised states (primal.motion.normalization); the paper: raw
start_windows: 1.0           # windows that start moving from standing drawn this many times as often (1: uniform,
                             # the paper; primal.data.dataset.window_weights, docs/diffusion.md)
slow_walk_windows: 1.0       # windows of a steady slow walk (0.3-0.9 m/s) drawn this many times as often (1: uniform,
                             # the paper; docs/diffusion.md#slow-walks)
speed_up_windows: 1.0        # windows that speed up by 30 % from a walk below 0.9 m/s drawn this many times as
                             # often (1: uniform, the paper; docs/diffusion.md#starts-that-never-get-going)
seed_noise: 0.0              # std of N(0, s²) added to the seed condition while training, in the normaliser's z
                             # (0: the paper; docs/diffusion.md#noisy-seeds): a seed read loosely, as a real one must be
self_seed:                   # exposure training (primal.train.module.SelfSeedConfig); PRIMAL's models only
  prob: 0.0                  # share of each batch seeded by the model's own rollout (0: teacher forcing, the paper)
  start_frac: 0.2            # from this fraction of max_steps on
  num_steps: 5               # K of that rollout
gradient_clip_val: null
num_workers: 0
accelerator: auto            # cpu | gpu | auto
devices: 1                   # e.g. 4 with strategy=ddp
strategy: auto
num_nodes: 1                 # > 1 under SLURM: Lightning reads the SLURM environment
precision: 32-true
log_every_n_steps: 10
keep_steps: false            # also copy the intermediate checkpoints into <out_dir>/steps/
validation:                  # the held-out loss curve (primal.train.validation.ValidationSettings)
  every: 5000                # steps between evaluations, plus one at the end (0: none)
  windows: 512               # windows per set: held-out (whole test-split sequences) and held-in (training)
  buckets: [0.0, 0.2, 0.5, 1.0]   # noise-level bucket edges as fractions of T: t in [0, 10), [10, 25), [25, 50)
  batch_size: 256            # windows per forward pass
  split: test                # the store split held out
resume: true                 # continue from checkpoints/<variant>/last.ckpt when it exists
variant: ${model.kind}_${data.horizon}f
ckpt_dir: checkpoints/${train.variant}
out_dir: models/${train.variant}
report_dir: reports/pretrain/${train.variant}
