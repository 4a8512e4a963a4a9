# AdaLN (DiT-style) ablation (docs/models.md).
kind: adaln
d_model: 256
depth: 10
heads: 8
ff: 2048
dropout: 0.1
