data:
  amass_root: ''
  raw_dir: data/raw/synthetic
  store_dir: data/prepared
  report_dir: reports/data
  fps: 30.0
  on_error: skip
  train_subsets:
  - ACCAD
  - BMLmovi
  - BMLrub
  - CMU
  - DFaust
  - Eyes_Japan_Dataset
  - HDM05
  - PosePrior
  - SOMA
  - MoSh
  - SSM
  test_subsets:
  - HumanEva
  - SFU
  horizon: 15
  shape_noise: 1.0
  vel_unit: m/frame
  synthetic:
    sizes: cpu
    seconds: null
    workers: null
bvh:
  joint_map: null
body:
  kind: mannequin
  model_path: null
  num_betas: 16
model:
  kind: incontext
  d_model: 128
  depth: 4
  heads: 4
  ff: 512
  dropout: 0.1
  history: 1
  history_stride: 1
diffusion:
  num_timesteps: 50
  beta_schedule: squaredcos_cap_v2
train:
  lr: 0.001
  lr_schedule: constant
  lr_min_ratio: 0.0
  adam_betas:
  - 0.9
  - 0.999
  weight_decay: 0.01
  batch_size: 64
  max_steps: 1500
  ckpt_every: 500
  ema_decay: 0.99
  ema_start_frac: 0.05
  loss:
    fk: 1.0
    fkv: 1.0
    standardised_fk_scale: 30.0
    foot_contact: 0.0
    contact_speed: 0.005
  normalize: true
  start_windows: 1.0
  slow_walk_windows: 1.0
  speed_up_windows: 1.0
  seed_noise: 0.0
  self_seed:
    prob: 0.0
    start_frac: 0.2
    num_steps: 5
  gradient_clip_val: null
  num_workers: 0
  accelerator: auto
  devices: 1
  strategy: auto
  num_nodes: 1
  precision: 32-true
  log_every_n_steps: 25
  keep_steps: false
  validation:
    every: 100
    windows: 256
    buckets:
    - 0.0
    - 0.2
    - 0.5
    - 1.0
    batch_size: 256
    split: test
  resume: true
  variant: incontext_15f
  ckpt_dir: checkpoints/incontext_15f
  out_dir: models/incontext_15f
  report_dir: reports/pretrain/incontext_15f
sampler:
  num_steps: 50
  spacing: trailing
eval:
  protocol: cbg
  part: null
  gather: true
  sweep_out: null
  models:
  - incontext_15f
  - adaln_15f
  - incontext_8f
  - dip
  - dart
  model_dir: models
  skip_missing: true
  out_dir: reports/eval
  store_dir: data/prepared
  data_report: reports/data/data_report.json
  seed: 0
  device: cpu
  batch_size: 64
  num_steps: 50
  model_num_steps:
    dip: null
    dart: null
  spacing: trailing
  ema: true
  runtime: torch
  rollout_overrides: {}
  betas_std: 1.0
  num_betas: 16
  selection: random
  gt_floor: none
  metrics:
    fps: 30.0
    up_axis: 1
    floor_height: 0.0
    foot_joints:
    - 10
    - 11
    pelvis_joint: 0
    left_hip: 1
    right_hip: 2
    contact_height: 0.05
    skate_speed: 0.15
    gmd_contact_height: 0.05
    gmd_skate_speed: 0.5
    gmd_window: 5
    penetration_height: -0.05
    control_start_frame: 30
  ard:
    kind: manifold
    max_poses: 20000
    joint_reduce: mean
    candidates: 32
    nrdf_path: null
    report_scale: 1000.0
  realism:
    subsets:
      HumanEva: 16
      SFU: 32
    num_frames: 240
    chunk_frames: null
  impulses:
    subsets:
      SFU: 15
    names:
    - left_kick
    - right_kick
    - run_forward
    - flip_back
    - roll_forward
    file: conf/control/impulses.yaml
    num_frames: 90
    chunk_frames: null
  cbg:
    subsets:
      SFU: 8
    directions_deg:
    - 0
    - 90
    - 180
    - 270
    speeds:
    - 1.0
    - 4.0
    num_frames: 90
    chunk_frames: null
    facing: true
    w_move: 50.0
    w_facing: 25.0
    horizontal: false
    guidance_mode: projection
    max_dv: 1.0
    max_turn_deg: 45.0
    guidance_final: true
    unguided_reference: true
  action:
    methods:
    - controlnet
    - omnicontrolnet
    - finetune
    base: incontext_15f
    adaptor_dir: models/adapt
    classifier: models/classifier/classifier.pt
    store_dir: data/prepared_actions
    data_report: reports/adapt/data/data_report.json
    per_label: 4
    num_frames: 90
    chunk_frames: null
    gamma: 1.0
    sweep_gammas:
    - 0.0
    - 0.5
    - 1.0
    - 2.0
    - 3.0
    sweep_methods:
    - controlnet
    sweep_dir: reports/diagnostics/gamma_sweep
  target:
    methods:
    - controlnet
    - omnicontrolnet
    - finetune
    base: incontext_15f
    adaptor_dir: models/adapt
    subsets:
      SFU: 8
    directions_deg:
    - 0
    - 90
    - 180
    - 270
    distances:
    - 1.0
    - 1.5
    num_frames: 60
    chunk_frames: null
    success_radius: 0.3
    gamma: 1.0
  tables:
    eval_dir: reports/eval
    out_dir: reports/tables
    protocols:
    - realism
    - impulses
    - cbg
    adapt_protocols:
    - action
    - target
diagnostics:
  fidelity:
    sampler:
      temperature: 1.25
      temperature_from_t: 40
    model: incontext_15f
    compare_models: []
    rows:
    - training_budget
    - sampler_steps
    - spacing
    - temperature
    - post_processing
    - seed_velocity
    - exposure
    steps_model: incontext_15f
    subsets: null
    num_frames: 240
    num_steps: 50
    sweep_steps:
    - 5
    - 10
    - 20
    - 50
    spacing_steps: 10
    temperatures:
    - temperature: 1.0
      temperature_from_t: 0
    - temperature: 2.0
      temperature_from_t: 25
    num_betas: 16
    still_seeds: 192
    steady_walks: 48
    out_dir: reports/diagnostics/fidelity
  cbg_weights:
    models:
    - incontext_15f
    num_steps:
    - 10
    - 50
    w_move:
    - 0.0
    - 12.5
    - 25.0
    - 50.0
    - 100.0
    facing_ratio: 0.5
    out_dir: reports/diagnostics/cbg_weights
  cbg_long:
    models:
    - incontext_15f
    num_frames: 240
    window_frames: 30
    directions_deg:
    - 90
    - 180
    - 270
    modes:
    - gradient
    - projection
    out_dir: reports/diagnostics/cbg_long
  runtimes:
    models:
    - incontext_15f
    - adaln_15f
    protocols:
    - realism
    - impulses
    runtimes:
    - torch
    - onnx-int8
    spread_seeds:
    - 1
    - 2
    out_dir: reports/diagnostics/runtimes
  real_seeds:
    clips_dir: ../shared/data/mocap
    clips:
    - amass-smplh/human_body_prior_amass_sample.npz
    - bvh/deep-motion-editing_example.bvh
    - bvh/xia_neutral_01_000.bvh
    - bvh/xia_neutral_16_000.bvh
    - bvh/xia_angry_13_000.bvh
    - bvh/xia_sexy_01_000.bvh
    seed_frame: 10
    seed_sweep: 8
    seed_draws: 4
    num_frames: 240
    num_betas: 16
    out_dir: reports/diagnostics/real_seeds
  corpus_coverage:
    clips_dir: ../shared/data/mocap
    clips: null
    target: 0.95
    max_poses: 20000
    candidates: 32
    out_dir: reports/diagnostics/corpus_coverage
study:
  protocol: realism
  ours: incontext_15f
  baselines:
  - dip
  - dart
  seed: 0
  out_dir: reports/study
  key_dir: reports/study/keys
  renderer: primal.render:render_pair
  realism:
    pairs_per_baseline: 2
    num_frames: 60
  impulses:
    pairs_per_impulse: 1
    num_frames: 45
  render:
    width: 320
    height: 180
    backend: egl
    mesh: convex
    smplx_model: null
  score:
    answers_dir: study/answers
    out: reports/study/bpr.json
tracking:
  uri: sqlite:///mlflow.db
  enabled: true
profile_name: cpu
baselines:
  dip:
    history: 10
    future: 20
  dart:
    latent_dim: 64
adapt:
  lr: 0.001
  ema_decay: 0.99
  batch:
    action: 16
    target: 32
  steps:
    action: 500
    target: 500
  ckpt_every: 200
seed: 0
device: cpu
experiment: primal
run_name: evaluate
