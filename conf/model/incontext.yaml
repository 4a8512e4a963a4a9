# InContext denoiser (the paper's model, docs/models.md). Sizes here are the paper's; profiles shrink them.
kind: incontext
d_model: 256
depth: 10
heads: 8
ff: 2048
dropout: 0.1
history: 1            # clean states conditioned on, the seed last: 1 = the seed alone (the paper); H > 1 adds
history_stride: 1     #   one token per state history_stride steps back from the seed (docs/models.md#history)
