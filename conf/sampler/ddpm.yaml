# Ancestral DDPM sampling; K <= T steps with trailing spacing (the release's "leading" is a bug).
num_steps: 50
spacing: trailing
