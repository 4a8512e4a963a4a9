# The R-precision action classifier (docs/adaptation.md#r-precision): pipelines/classifier.py.
# Sizes are the cpu profile's; conf/profile/<profile>.yaml overrides them under `classifier:`.
# Each key is a field of primal.stages.classifier.ClassifierSettings (a new key needs its field there).
store_dir: data/prepared_actions   # the labelled store (train/, test/; subset = label): written by pipelines/prepare_actions.py
data_report: reports/adapt/data/data_report.json   # its data report (the `synthetic` flag), if present
window: 30             # frames per canonical window
stride: 5              # between training windows (overlapping)
steps: 400
batch_size: 64
lr: 1.0e-3
weight_decay: 0.01
dropout: 0.1
mirror: true           # left-right mirror augmentation (p = 0.5)
d_model: 64
depth: 4
heads: 4
ff: 128
test_chunk_frames: 90  # test clips are cut into non-overlapping chunks of this many frames
out_dir: models/classifier
report_dir: reports/adapt/classifier
