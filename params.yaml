# Pipeline parameters read by dvc.yaml. Change them with `dvc exp run -S profile=smoke` or edit here.
profile: cpu        # smoke | cpu | paper (conf/profile/)
amass_root: ""      # empty: the embedded synthetic data; else the root of AMASS-layout SMPL-X N files
bvh_joint_map: ""   # empty: BVH files use the built-in CMU / Mixamo / 100STYLE / LAFAN1 names; else a map (docs/data.md#bvh)
actions_root: ""    # empty: the embedded SYNTHETIC action clips; else <root>/<label>/<motion files> (docs/adaptation.md)
device: cpu         # cpu | cuda
motor_model: incontext_15f_long  # the model of the fidelity study and of generate@: the cpu profile's, trained once, long,
                                 # and frozen in git (stage pretrain_long, README); incontext_15f at other profiles
demo:                  # stages generate@{impulse,goal}: the two `primal generate` demos (docs/pipeline.md)
  num_steps: 50        # K (the paper's)
  mode: projection     # goal guidance: projection (x0 turned / sheared, docs/control.md) | gradient (the release)
  w_move: 50.0         # full correction per segment (projection); the release weights (gradient)
  w_facing: 25.0
study_answers: study/answers  # stage study_score: the folder of the study page's answer files (empty: no answers)
