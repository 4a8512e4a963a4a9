"""Embeddings shared by the denoisers (docs/models.md).

Sinusoidal table (Vaswani et al. 2017): row p = [sin(p w_0), cos(p w_0), sin(p w_1), cos(p w_1), ...]
with w_k = 10000^(-2k/d) (sin on even channels, cos on odd ones). Used twice:
  - positional encoding: added to the tokens, no dropout, no parameters;
  - timestep embedding: the table over the T = 50 diffusion steps (a buffer, not learned), then
    Linear(d, d) - SiLU - Linear(d, d). The hidden width is d, not DiT's 4d: with 4d the paper-size
    models would have 13.88 M / 17.95 M parameters instead of the paper's 13.49 M / 17.56 M.
Seed embedding: Linear(dim_state -> d) of the clean seed state.
Tables are non-persistent buffers: they follow ``.to(device)`` and stay out of checkpoints.
"""
from __future__ import annotations

import math

import torch
from torch import nn


def sinusoidal_table(num_positions: int, dim: int, base: float = 10000.0) -> torch.Tensor:
    """(num_positions, dim) float32 table, computed in float64."""
    if dim % 2:
        raise ValueError(f"sinusoidal table needs an even dim, got {dim}")
    pos = torch.arange(num_positions, dtype=torch.float64)[:, None]  # (P, 1)
    freqs = torch.exp(-math.log(base) * torch.arange(0, dim, 2, dtype=torch.float64) / dim)  # (d/2,)
    table = torch.zeros(num_positions, dim, dtype=torch.float64)
    table[:, 0::2] = torch.sin(pos * freqs)
    table[:, 1::2] = torch.cos(pos * freqs)
    return table.float()


class SinusoidalPositionalEncoding(nn.Module):
    """h (B, L, d) -> h + PE[:L] for L <= max_len."""

    def __init__(self, dim: int, max_len: int = 256):
        super().__init__()
        self.max_len = max_len
        self.register_buffer("table", sinusoidal_table(max_len, dim), persistent=False)  # (max_len, d)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        L = h.shape[1]
        if L > self.max_len:
            raise ValueError(f"sequence of {L} tokens exceeds the positional table ({self.max_len})")
        return h + self.table[:L].to(h.dtype)  # (B, L, d)


class TimestepEmbedding(nn.Module):
    """t (B,) long in [0, T) -> (B, d): sinusoidal table lookup, then Linear-SiLU-Linear."""

    def __init__(self, num_timesteps: int, dim: int, hidden: int | None = None):
        super().__init__()
        hidden = hidden or dim
        self.num_timesteps = num_timesteps
        self.register_buffer("table", sinusoidal_table(num_timesteps, dim), persistent=False)  # (T, d)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.SiLU(), nn.Linear(hidden, dim))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.table[t])  # (B, d)


class SeedEmbedding(nn.Module):
    """seed (B, dim_state) -> (B, d)."""

    def __init__(self, dim_state: int, dim: int):
        super().__init__()
        self.proj = nn.Linear(dim_state, dim)

    def forward(self, seed: torch.Tensor) -> torch.Tensor:
        return self.proj(seed)  # (B, d)
