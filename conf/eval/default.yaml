# Evaluation protocols and metrics (docs/evaluation.md). The values here are the paper's (profile=paper
# changes nothing); conf/profile/{smoke,cpu}.yaml shrink counts, lengths and steps under `eval:`.
# Used by pipelines/evaluate.py (stage evaluate@<protocol>) and pipelines/tables.py (stage tables).
protocol: realism            # the protocol one evaluate run computes: realism | impulses | cbg
part: null                   # a model name: evaluate only it, into out_dir/parts/<protocol>/<model> (DVC)
gather: false                # true: merge the parts of `models` into out_dir/<protocol> (DVC)
sweep_out: null              # pipelines/evaluate_adapt.py: a folder = write this run as a gamma-sweep part there
models: [incontext_15f, adaln_15f, incontext_8f, dip, dart]  # evaluated in this order
model_dir: models            # checkpoint of model <name>: <model_dir>/<name>/model.ckpt
skip_missing: true           # a model without a checkpoint is listed under `skipped`, not fatal
out_dir: reports/eval        # reports/eval/<protocol>/{metrics.json,per_sequence.csv,traces.csv,*.png}
store_dir: ${data.store_dir} # initial states: <store_dir>/test; ARD reference poses: <store_dir>/train
data_report: ${data.report_dir}/data_report.json  # its `data` key names the data in every caption
seed: 0                      # initial-state choice, random betas and sampling noise
device: ${device}
batch_size: 256              # sequences per generate() call: a protocol is a few large batches
num_steps: ${sampler.num_steps}   # denoising steps per segment for our models (paper: 50)
model_num_steps: {dip: null, dart: null}  # per-model override; null = the model's own full schedule
spacing: ${sampler.spacing}
ema: true                    # evaluate the EMA weights
runtime: torch               # what runs every denoiser of the protocols, studies and diagnostics: torch | onnx |
                             # onnx-int8 (ONNX Runtime, CPU; docs/models.md#runtimes); recorded in every report
rollout_overrides: {}        # RolloutConfig fields, e.g. {snap: false}; {} = all post-processing on
betas_std: 1.0               # betas ~ N(0, betas_std^2 I), one draw per initial state, shared by models
num_betas: ${body.num_betas}
selection: random            # which chunks when more exist than asked: random (seeded) | first
gt_floor: none               # ground-truth rows: none (data as stored) | initial (lowest joint of
                             # the first two frames at 1 cm, as the rollout does) | min (chunk minimum at 0)

# Every threshold and joint index of the metrics, in one place (-> primal.eval.metrics.MetricConfig);
# the resolved block is written into every metrics file.
metrics:
  fps: 30.0
  up_axis: 1                 # Y-up
  floor_height: 0.0
  foot_joints: [10, 11]      # left_foot, right_foot
  pelvis_joint: 0
  left_hip: 1
  right_hip: 2
  contact_height: 0.05       # ASR: |foot height| < 5 cm ...
  skate_speed: 0.15          # ... and horizontal speed > 0.15 m/s, both feet
  gmd_contact_height: 0.05   # ASR, GMD/OmniControl variant: either foot ...
  gmd_skate_speed: 0.5       # ... 5-frame-averaged speed > 0.5 m/s
  gmd_window: 5
  penetration_height: -0.05  # ANCR: lowest joint below -5 cm collides
  control_start_frame: 30    # CBG errors measured from this frame on

# ARD. Default: licence-free nearest-training-pose distance (primal.eval.metrics.PoseManifold),
# mean geodesic angle per body joint to the nearest of `max_poses` training poses, in rad/joint.
# It is NOT the paper's NRDF distance (a different unit and scale): tables say so.
ard:
  kind: manifold             # manifold | nrdf (a user-provided NRDF export at nrdf_path)
  max_poses: 200000          # training poses subsampled (seeded) as the reference set
  joint_reduce: mean
  candidates: 32
  nrdf_path: null
  report_scale: 1000.0       # tables print ARD x 1e-3, as the paper

realism:                     # Tab. 1
  subsets: {HumanEva: 80, SFU: 160}   # initial states per test subset
  num_frames: 240            # 8 s
  chunk_frames: null         # non-overlapping chunk length; null = num_frames (GT row = the chunk).
                             # docs/evaluation.md does not give it. AMASS HumanEva/SFU (~8.5/15 min) may hold
                             # fewer than 80/160 240-frame chunks: the counts are recorded; e.g.
                             # chunk_frames=150 reaches them (the GT row is then 150 frames long)

impulses:                    # Tab. 2
  subsets: {SFU: 45}
  names: [left_kick, right_kick, run_forward, flip_back, roll_forward]
  file: conf/control/impulses.yaml
  num_frames: 90             # 3 s
  chunk_frames: null

cbg:                         # classifier-based guidance: directions x speeds (primal.eval.protocols.settings.CbgSettings;
                             # guidance defaults: primal.rollout.settings.GuidanceSettings)
  subsets: {SFU: 45}         # not stated in docs/evaluation.md: we reuse Tab. 2's 45 SFU initial states
  directions_deg: [0, 90, 180, 270]   # relative to each initial state's facing; 90 = its left
  speeds: [1.0, 4.0]         # m/s
  num_frames: 90
  chunk_frames: null
  facing: true               # also guide the facing direction towards the movement direction
  w_move: 50.0
  w_facing: 25.0
  horizontal: false          # true: the movement loss ignores the vertical mean velocity
  guidance_mode: projection  # projection: x0 turned / sheared towards the goals in x0's own units (primal.rollout.
                             # guidance.ProjectionGuidance, docs/control.md#projection-mode; the default) |
                             # gradient: docs/control.md#gradient-mode, the release (diagnostic cbg_weights)
  max_dv: 1.0                # projection: m/s of speed change per segment at most
  max_turn_deg: 45.0         # projection: degrees of turn per segment at most
  guidance_final: true       # projection: also correct the sampler's last estimate
  unguided_reference: true   # also roll out each initial state without guidance (reference row)

action:                      # Tab. 3 (stage evaluate_adapt@action, pipelines/evaluate_adapt.py): each adaptor asked
  methods: [controlnet, omnicontrolnet, finetune]   # for every action from every initial state; plus the base's row
  base: incontext_15f        # the base the adaptors were trained on (models/<base>/model.ckpt): the reference row
  adaptor_dir: models/adapt  # <adaptor_dir>/<method>_action/adaptor.pt
  classifier: models/classifier/classifier.pt   # R-precision (stage classifier)
  store_dir: data/prepared_actions              # initial states: chunks of the labelled test clips
  data_report: reports/adapt/data/data_report.json
  per_label: 10              # initial states per label (not stated in the paper)
  num_frames: 90             # 3 s
  chunk_frames: null         # null = num_frames
  gamma: 1.0                 # CFG scale (the paper evaluates at 1)
  sweep_gammas: [0.0, 0.5, 1.0, 2.0, 3.0]       # stage gamma_sweep (ControlNet): a Hydra multirun over eval.action.gamma
  sweep_methods: [controlnet]
  sweep_dir: reports/diagnostics/gamma_sweep   # stage gamma_sweep's report (primal.diagnostics.gamma_sweep)

target:                      # target reaching (stage evaluate_adapt@target)
  methods: [controlnet, omnicontrolnet, finetune]
  base: incontext_15f
  adaptor_dir: models/adapt  # <adaptor_dir>/<method>_target/adaptor.pt
  subsets: {SFU: 45}         # initial states from the pretraining test split (as CBG's; not stated in the paper)
  directions_deg: [0, 90, 180, 270]   # relative to the initial facing; 90 = its left
  distances: [1.0, 1.5]      # m
  num_frames: 60             # 2 s
  chunk_frames: null
  success_radius: 0.3        # m: a run "reaches" when the pelvis comes this close
  gamma: 1.0

tables:
  eval_dir: ${eval.out_dir}
  out_dir: reports/tables
  protocols: [realism, impulses, cbg]
  adapt_protocols: [action, target]
