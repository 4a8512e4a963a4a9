"""DiP-style baseline (docs/models.md#baselines): diffusion over N future states conditioned on M past states.

DiP (Tevet et al., "CLoSD", 2025) generates the next N = 40 frames from the last M = 20 with a
10-step diffusion transformer. Here it uses PRIMAL's 267-d state, data and losses, and the
in-context conditioning of :mod:`primal.models.incontext`:

  c   = TimestepEmbedding(t)                                       (B, 1, d)   one time token
  p   = Linear(267 -> d)(history)                                  (B, M, d)   clean past states
  h   = Linear(267 -> d)(x_t)                                      (B, N, d)   noisy future states
  h   = blocks(PE([c ; p ; h]))                                    (B, 1+M+N, d) full attention
  out = Linear(d -> 267)(h[:, 1+M:])                               (B, N, D)   the future only

All M + N states are in the canonical frame of the last history state (frame M-1 of the window),
so that state is the rollout's seed; the N returned states are all new (``includes_seed`` False).
Blocks are the InContext ones (pre-LN ``TransformerEncoderLayer``, SiLU); the past and the future
have their own input projections (which is how the network tells them apart, besides the
positional encoding). Sizes follow ``d_model`` / ``depth`` / ``heads`` / ``ff`` of the profile.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from primal.models.embeddings import SinusoidalPositionalEncoding, TimestepEmbedding


class DiPDenoiser(nn.Module):
    """x0_hat (B, N, D) = G(x_t (B, N, D), t (B,), history (B, M, D) or the seed (B, D) if M = 1)."""

    includes_seed = False  # the N outputs follow the last history state

    def __init__(self, dim_state: int = 267, d_model: int = 256, depth: int = 10, heads: int = 8,
                 ff: int = 2048, dropout: float = 0.1, history: int = 20, future: int = 40,
                 num_timesteps: int = 10, max_len: int = 256):
        super().__init__()
        if history < 1 or future < 1:
            raise ValueError(f"DiP needs history >= 1 and future >= 1, got {history} and {future}")
        self.dim_state, self.d_model, self.depth = dim_state, d_model, depth
        self.history, self.future, self.num_timesteps = history, future, num_timesteps
        self.horizon = future  # states returned per segment
        self.in_proj = nn.Linear(dim_state, d_model)
        self.hist_proj = nn.Linear(dim_state, d_model)
        self.time_emb = TimestepEmbedding(num_timesteps, d_model)
        self.pos_enc = SinusoidalPositionalEncoding(d_model, max_len=max(max_len, 1 + history + future))
        self.blocks = nn.ModuleList([
            nn.TransformerEncoderLayer(d_model, heads, dim_feedforward=ff, dropout=dropout,
                                       activation=F.silu, batch_first=True, norm_first=True)
            for _ in range(depth)
        ])
        self.out_proj = nn.Linear(d_model, dim_state)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, history: torch.Tensor) -> torch.Tensor:
        if history.dim() == 2:  # the rollout passes the seed alone when M = 1
            history = history[:, None]
        b, m = history.shape[:2]
        if m != self.history or x_t.shape[1] != self.future:
            raise ValueError(f"DiP expects {self.history} history and {self.future} future states, "
                             f"got {m} and {x_t.shape[1]}")
        if t.dim() == 0:
            t = t.expand(b)
        c = self.time_emb(t)[:, None]  # (B, 1, d)
        h = torch.cat([c, self.hist_proj(history), self.in_proj(x_t)], dim=1)  # (B, 1+M+N, d)
        h = self.pos_enc(h)
        for block in self.blocks:
            h = block(h)
        return self.out_proj(h[:, 1 + m:])  # (B, N, D)
