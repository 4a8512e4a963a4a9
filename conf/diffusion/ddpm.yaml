# DDPM with the cosine schedule, x0-prediction (docs/diffusion.md).
num_timesteps: 50
beta_schedule: squaredcos_cap_v2
