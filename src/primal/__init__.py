"""PRIMAL: an autoregressive diffusion motor system for 3D avatars."""
