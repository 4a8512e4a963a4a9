# Ancestral DDPM sampling; K <= T steps with trailing spacing (the release's "leading" is a bug).
# Fields of primal.diffusion.settings.SamplerSettings (its defaults; also temperature, temperature_from_t).
num_steps: 50
spacing: trailing
