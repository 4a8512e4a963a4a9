# Data preparation and windows (docs/state.md, docs/data.md).
amass_root: ""                 # empty: the embedded synthetic dataset; else an AMASS-layout root
raw_dir: data/raw/synthetic    # where `synthesize` writes the embedded dataset
store_dir: data/prepared       # the prepared store (train/ and test/)
report_dir: reports/data
fps: 30.0
on_error: skip                 # skip: record rejected files in the report | raise: stop at the first
train_subsets: [ACCAD, BMLmovi, BMLrub, CMU, DFaust, Eyes_Japan_Dataset, HDM05, PosePrior, SOMA, MoSh, SSM]
test_subsets: [HumanEva, SFU]
horizon: 15                    # states per segment N; windows load N + 1 frames
shape_noise: 1.0               # sigma of N(0, sigma^2) noise on betas per window (0: ground truth)
vel_unit: m/frame              # m/frame (released models) | m/s
synthetic:                     # the embedded dataset (primal.data.synthetic)
  sizes: cpu                   # a size preset (smoke | cpu) or sequences per subset (int)
  seconds: null                # null: the preset's clip lengths
  workers: null                # processes writing the clips (the same files for any count); null: one per CPU core
