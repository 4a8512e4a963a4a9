# InContext denoiser (the paper's model, docs/models.md). Sizes here are the paper's; profiles shrink them.
kind: incontext
d_model: 256
depth: 10
heads: 8
ff: 2048
dropout: 0.1
