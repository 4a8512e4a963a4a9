# Pipeline parameters read by dvc.yaml. Change them with `dvc exp run -S profile=smoke` or edit here.
profile: cpu        # smoke | cpu | paper (conf/profile/)
amass_root: ""      # empty: the embedded synthetic data; else the root of AMASS-layout SMPL-X N files
device: cpu         # cpu | cuda
