# DART-style baseline (docs/models.md#baselines): a VAE over primitives of 2 history + 8 future states and a
# 10-step latent diffusion model (residual MLP), trained jointly in one
# `pipelines/pretrain.py model=dart` run on PRIMAL's data and 267-d states. Windows hold
# history + future states (+1 loaded frame); data.horizon does not apply.
# depth = layers of the VAE encoder, of its decoder, and blocks of the latent MLP (each); profiles
# set d_model/depth/heads/ff as for every model, and the latent size (`baselines.dart`).
kind: dart
d_model: 256
depth: 4
heads: 8
ff: 2048
dropout: 0.1
history: 2
future: 8
latent_tokens: 1
num_timesteps: 10           # the latent chain's T (used instead of diffusion.num_timesteps)
kl_weight: 1.0e-4           # KL(q(z|.) || N(0, I)) weight in the VAE loss (mean over latent entries)
latent_weight: 1.0          # latent diffusion loss weight
latent_dim: ${baselines.dart.latent_dim}
