# DiP-style baseline (docs/models.md#baselines): M past states -> N future states, a 10-step diffusion transformer,
# trained by `pipelines/pretrain.py model=dip` on PRIMAL's data and 267-d states. Windows hold
# history + future states (+1 loaded frame); data.horizon does not apply.
# Sizes are the paper profile's (InContext-sized blocks); profiles set d_model/depth/heads/ff as
# for every model; history/future come from the profile's `baselines.dip` (the paper's DiP: M = 20,
# N = 40; small windows for the CPU profiles). Override with model.history=... directly.
kind: dip
d_model: 256
depth: 10
heads: 8
ff: 2048
dropout: 0.1
num_timesteps: 10           # DiP's own chain length T (used instead of diffusion.num_timesteps)
history: ${baselines.dip.history}
future: ${baselines.dip.future}
