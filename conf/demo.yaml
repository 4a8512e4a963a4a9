# `primal demo`: a live rollout in the browser (viser), steered in real time (docs/demo.md).
#   primal demo                                   # these defaults; open the printed URL
#   primal demo checkpoint=models/adaln_15f/model.ckpt num_steps=20 auto_k=true
#   primal demo init.file=path/to/clip.npz record=outputs/session.npz
#   primal demo host=0.0.0.0 port=8081            # reachable from other machines (prints a warning)
#   primal demo --cfg                             # print the resolved config and exit
defaults:
  - control: impulses        # conf/control/impulses.yaml: one button per impulse
  - bvh: default             # conf/bvh/default.yaml: bvh.joint_map for a BVH init.file of another skeleton
  - sampler/free_motion@_here_   # conf/sampler/free_motion.yaml: temperature, temperature_from_t (the motor model's)
  - _self_

checkpoint: models/incontext_15f_long/model.ckpt   # the motor model, in git (dvc.yaml stage pretrain_long)
ema: true
runtime: torch               # what runs the denoiser: torch | onnx | onnx-int8 (ONNX Runtime, CPU; docs/models.md#runtimes);
                             # auto_k measures the runtime it runs; a recording names it
device: cpu
threads: auto                # auto = 1 torch thread on the CPU (batch 1 is faster so; leaves a core to the page)
seed: 0
spacing: trailing
postprocess: {reproject: true, snap: true, inertialize: true}

host: 127.0.0.1              # loopback only; any other host is served with a printed warning
port: 8080                   # viser moves to the next free port when taken
num_steps: 10                # K at start (live slider 1..50); real-time factor per K: reports/benchmarks/demo.md
ahead: auto                  # frames kept buffered before the next segment starts: auto (1.3x the recent
                             # compute time) or a number; more = fewer stalls, slower reaction to controls
replan: true                 # a control drops the buffered frames after `ahead` and re-plans from there
                             # (latency ~ one segment's compute); false: it waits for the buffered segments
auto_k: false                # lower K automatically when generation falls behind real time
min_k: 2                     # auto_k never goes below this
follow: true                 # camera follows the avatar
duration: null               # seconds until the demo exits by itself (null: until Ctrl-C)

init:                        # initial state, as `primal generate`
  file: null                 # a motion file; null: the prepared test split
  frame: 0
  split: data/prepared/test
  split_index: 0
reset: random                # Reset picks a random sequence of the split (random frame of a file) | same

goal:                        # the Steer panel's start values and the CBG settings (params.yaml demo block)
  steer: false               # off: the model moves freely
  speed: 1.0                 # m/s
  direction: null            # world yaw (deg, 0 = +z, 90 = +x); null: the initial facing
  face_movement: true
  mode: projection
  w_move: 50.0
  w_facing: 25.0

adaptor: null                # an adaptor file (models/adapt/<method>_<control>/adaptor.pt, pipelines/adapt.py): its
                             # controls (action selector + CFG scale, or a target clicked on the floor) join the page
adaptor_cfg:
  action: null               # the first action (null: the adaptor's first label)
  gamma: null                # CFG scale (null: the adaptor's own, else 1)
  target: null               # [x, z] world target to start with (null: none until a click on the floor)
record: null                 # path.npz: record from the start, saved on exit (and by the Record button)
