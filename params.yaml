# Pipeline parameters read by dvc.yaml. Change them with `dvc exp run -S profile=smoke` or edit here.
profile: cpu        # smoke | cpu | paper (conf/profile/)
amass_root: ""      # empty: the embedded synthetic data; else the root of AMASS-layout SMPL-X N files
device: cpu         # cpu | cuda
demo:                  # stages generate@{impulse,goal} (the README's `primal generate` demos)
  num_steps: 10        # K and CBG weights: the best stable cpu-profile setting in
  w_move: 100.0        # reports/studies/cbg_weights (the release values of docs/control.md are K = 50, 50 / 25;
  w_facing: 50.0       # on the short-trained cpu models they steer less)
