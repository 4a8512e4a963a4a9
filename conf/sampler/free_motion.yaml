# The motor model moving on its own: the sampler's temperature for free motion (`primal generate`, `primal demo`,
# the fidelity study's pipeline row and the real-clip continuations). x1.25 the noise on the steps t >= 40 (the
# first 10 of 50, where a segment chooses to stay or to start) brings back the starts the converged denoiser
# hedges away (docs/diffusion.md#temperature). The paper's tables sample with plain DDPM (temperature 1).
temperature: 1.25
temperature_from_t: 40
