# Pipeline parameters read by dvc.yaml. Change them with `dvc exp run -S profile=smoke` or edit here.
profile: cpu        # smoke | cpu | paper (conf/profile/)
amass_root: ""      # empty: the embedded synthetic data; else the root of AMASS-layout SMPL-X N files
device: cpu         # cpu | cuda
demo:                  # stage generate@goal (the README's `primal generate` goal demo): CBG weights
  w_move: 50.0         # SPEC §6's release values; reports/studies/cbg_weights shows what else works
  w_facing: 25.0
