model:
  base_checkpoint: /work/main/models/incontext_15f/model.ckpt
  method: finetune
  control: target
  num_actions: 1
  labels: []
train:
  shape_noise: 1.0
  loss:
    fk: 1.0
    fkv: 1.0
  normalize: true
  vel_scale: 1.0
  num_timesteps: 50
  lr: 0.001
  adam_betas:
  - 0.9
  - 0.999
  weight_decay: 0.01
  max_steps: 600
  ema_decay: 0.99
  ema_start_frac: 0.05
  seed: 0
  self_seed:
    prob: 0.0
body:
  kind: mannequin
  model_path: null
  num_betas: 16
