# Perceptual-study sets (docs/study.md): pipelines/videos.py (stages videos@{realism,impulses}) and the
# scoring stage study_score. The sizes here are the paper's study; conf/profile/{cpu,smoke}.yaml shrink them.
protocol: realism            # the set one videos run builds: realism (Tab. 1 states) | impulses (Tab. 2)
ours: incontext_15f          # the model every pair compares against a baseline
baselines: [dip, dart]       # the tables' baselines (of eval.models; the ablations adaln_15f / incontext_8f are not)
seed: ${eval.seed}           # which states, the left/right order and the pair ids (the rollouts use eval.seed)
out_dir: reports/study       # <out_dir>/<protocol>/ (videos, manifest, page); the key apart:
key_dir: reports/study/keys  # <key_dir>/<protocol>.json (never inside the set)
renderer: primal.render:render_pair   # module:function with the render_pair contract (tests pass a fake)
realism: {pairs_per_baseline: 50, num_frames: null}   # states drawn (seeded) from Tab. 1's; null: its 240 frames
impulses: {pairs_per_impulse: 30, num_frames: null}   # per impulse (eval.impulses.names) and baseline, Tab. 2 states
render:                      # primal.render.RenderSettings
  width: 640
  height: 360
  backend: egl               # egl | osmesa
  mesh: convex
  smplx_model: null          # an SMPL-X model file: render the SMPL-X mesh instead of the mannequin
score:                       # stage study_score: `primal study score <answers_dir> --set ...`
  answers_dir: study/answers
  out: reports/study/bpr.json
