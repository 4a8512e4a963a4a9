# `primal generate`: roll out a trained model from an initial state and write an AMASS-layout
# SMPL-X N npz (Z-up, like AMASS; `primal.data.loading.load_motion` reads it back).
#   primal generate                                   # these defaults
#   primal generate num_frames=450 num_steps=10 seed=3 out=outputs/walk.npz
#   primal generate init.file=path/to/clip.npz init.frame=120 betas=random
#   primal generate impulse=left_kick num_frames=90
#   primal generate goal.speed=1.5 goal.direction=90
#   primal generate 'goal.schedule=[{frame: 0, speed: 1.0, direction: 0}, {frame: 120, speed: 2.0, direction: 90}]'
#   primal generate --cfg                             # print the resolved config and exit
# A primary config (it does not compose conf/config.yaml): the checkpoint carries the model, body
# and diffusion settings. Relative paths are relative to the working directory.
defaults:
  - control: impulses        # conf/control/impulses.yaml -> control.impulses.<name>
  - bvh: default             # conf/bvh/default.yaml: bvh.joint_map for a BVH init.file of another skeleton
  - sampler/free_motion@_here_   # conf/sampler/free_motion.yaml: temperature, temperature_from_t (the motor model's)
  - _self_

checkpoint: models/incontext_15f_long/model.ckpt   # the motor model, in git (dvc.yaml stage pretrain_long)
ema: true                    # sample with the EMA weights (docs/diffusion.md)
runtime: torch               # what runs the denoiser: torch | onnx | onnx-int8 (ONNX Runtime, CPU; docs/models.md#runtimes)
device: cpu                  # cpu | cuda | cuda:N
threads: auto                # torch threads: auto = 1 for one sample on the CPU (faster than 2), else torch's
                             # default; null = torch's default; or a number
seed: 0                      # sampling noise (and random betas)
num_frames: 240              # frames to generate at 30 fps (8 s); each segment adds 14
num_samples: 1               # sequences generated in one batch from the same initial state (out_000.npz, ...)
num_steps: 50                # denoising steps K per segment (paper: 50; 10 is ~5x faster)
spacing: trailing            # timestep spacing of a K-step chain: trailing | linspace | leading (release bug)
# temperature, temperature_from_t: x the sampler's noise on the steps t >= temperature_from_t (1: plain DDPM);
# the motor model's (x1.25 on t >= 40) from conf/sampler/free_motion.yaml

init:
  file: null                 # a motion file (AMASS SMPL-X N / SMPL-H npz, .smpl); null: the prepared test split
  frame: 0                   # index (at 30 fps) of the first of the two initial frames
  split: data/prepared/test  # prepared store split used when file is null
  split_index: 0             # which sequence of that split

betas: null                  # null: the initial state's betas | random: N(0, I) per sample (seeded)

postprocess:                 # docs/rollout.md, each switchable
  reproject: true            # next seed's joints = FK of its parameters
  snap: true                 # ground snapping of every segment (lowest joint 1 cm above the floor)
  inertialize: true          # blend each segment into its seed

impulse: null                # null or a name under control.impulses (left_kick, right_kick, run_forward, flip_back, roll_forward)

adaptor: null                # an adaptor file (pipelines/adapt.py, docs/adaptation.md) over this checkpoint:
action: null                 #   action adaptor: a label (kick) or a schedule [{frame: 0, action: walk}, {frame: 90, action: punch}]
target: null                 #   target adaptor: a world point [x, z] on the floor to walk to
cfg_scale: null              #   classifier-free guidance scale (null: the adaptor's own, else 1)

goal:                        # classifier-based guidance (docs/control.md); all null = no guidance
  speed: null                # m/s; direction null -> along the initial facing direction
  direction: null            # degrees, ABSOLUTE world yaw about +y: 0 = world +z, 90 = world +x (without a speed: facing only)
  turn: null                 # degrees RELATIVE to the initial facing: +90 = the body's left, -90 its right (instead of direction)
  facing: null               # degrees; null -> face `direction` when face_movement
  face_movement: true        # also turn to face the movement direction
  horizontal: false          # true: only the xz part of the velocity counts (else also no vertical drift)
  mode: projection           # projection: x0 turned / sheared towards the goal (docs/control.md#projection-mode) |
                             # gradient: docs/control.md#gradient-mode, the release
  w_move: 50.0               # docs/control.md (m/frame units, the release's scaling); projection: 50 = full correction
  w_facing: 25.0
  schedule: []               # [{frame, speed, direction | turn, facing}]: from `frame` on, these keys
                             # override the ones above (the last entry at or before a segment's start counts)

tracking:                    # an MLflow run of this generation (the DVC stages generate@ turn it on)
  enabled: false
  uri: sqlite:///mlflow.db
  experiment: primal

out: outputs/generated.npz   # written atomically; a .json with the resolved config and timing next to it
progress: true               # tqdm progress bar (stderr)
print_segments: true         # one timing line per segment
