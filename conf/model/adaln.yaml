# AdaLN (DiT-style) ablation (SPEC §3).
kind: adaln
d_model: 256
depth: 10
heads: 8
ff: 2048
dropout: 0.1
