"""AdaLN denoiser (DiT-style ablation of docs/models.md): the condition modulates every block.

  c   = TimestepEmbedding(t) + SeedEmbedding(seed)                    (B, d)  not a token
  h   = PE(Linear(267 -> d)(x_t))                                      (B, N, d)
  per block, (shift1, scale1, gate1, shift2, scale2, gate2) = Linear(d -> 6d)(SiLU(c)):
      h = h + gate1 * Attn(LN(h) (1 + scale1) + shift1)
      h = h + gate2 * MLP(LN(h) (1 + scale2) + shift2)                  MLP d-2048-d, SiLU
  out = Linear(d -> 267)(LN(h) (1 + scale) + shift), (shift, scale) = Linear(d -> 2d)(SiLU(c))

LayerNorms have no affine parameters (eps 1e-6); dropout (0.1) only on the attention
probabilities. The per-block modulation Linear is zero-initialised ("adaLN-Zero"): every block is
the identity at initialisation. The final modulation keeps PyTorch's default init (as released).
Parameters at d = 256, depth 10, FF 2048: 68,608 (in) + 131,584 (time) + 68,608 (seed)
+ 10 x 1,708,800 (attention 263,168 + MLP 1,050,880 + modulation 394,752) + 131,584 (final
modulation) + 68,619 (out) = 17,557,003 (the paper: 17.56 M; without the final modulation 17.43 M,
with a 4d time MLP 17.95 M).
"""
from __future__ import annotations

import torch
from torch import nn

from primal.models.embeddings import SeedEmbedding, SinusoidalPositionalEncoding, TimestepEmbedding


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """x (B, L, d), shift and scale (B, d) -> x (1 + scale) + shift."""
    return x * (1 + scale[:, None]) + shift[:, None]


class AdaLNBlock(nn.Module):
    """h (B, L, d), c (B, d) -> h (B, L, d)."""

    def __init__(self, d_model: int = 256, heads: int = 8, ff: int = 2048, dropout: float = 0.1,
                 eps: float = 1e-6):
        super().__init__()
        self.norm1 = nn.LayerNorm(d_model, elementwise_affine=False, eps=eps)
        self.attn = nn.MultiheadAttention(d_model, heads, dropout=dropout, batch_first=True)
        self.norm2 = nn.LayerNorm(d_model, elementwise_affine=False, eps=eps)
        self.mlp = nn.Sequential(nn.Linear(d_model, ff), nn.SiLU(), nn.Linear(ff, d_model))
        self.modulation = nn.Sequential(nn.SiLU(), nn.Linear(d_model, 6 * d_model))
        nn.init.zeros_(self.modulation[-1].weight)
        nn.init.zeros_(self.modulation[-1].bias)

    def forward(self, h: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        shift1, scale1, gate1, shift2, scale2, gate2 = self.modulation(c).chunk(6, dim=-1)  # 6 x (B, d)
        a = modulate(self.norm1(h), shift1, scale1)  # (B, L, d)
        h = h + gate1[:, None] * self.attn(a, a, a, need_weights=False)[0]
        h = h + gate2[:, None] * self.mlp(modulate(self.norm2(h), shift2, scale2))
        return h


class AdaLNFinalLayer(nn.Module):
    """h (B, L, d), c (B, d) -> (B, L, dim_out)."""

    def __init__(self, d_model: int, dim_out: int, eps: float = 1e-6):
        super().__init__()
        self.norm = nn.LayerNorm(d_model, elementwise_affine=False, eps=eps)
        self.modulation = nn.Sequential(nn.SiLU(), nn.Linear(d_model, 2 * d_model))
        self.linear = nn.Linear(d_model, dim_out)

    def forward(self, h: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        shift, scale = self.modulation(c).chunk(2, dim=-1)  # 2 x (B, d)
        return self.linear(modulate(self.norm(h), shift, scale))


class AdaLNDenoiser(nn.Module):
    def __init__(self, dim_state: int = 267, d_model: int = 256, depth: int = 10, heads: int = 8,
                 ff: int = 2048, dropout: float = 0.1, horizon: int = 15, num_timesteps: int = 50,
                 max_len: int = 256):
        super().__init__()
        self.dim_state, self.d_model, self.depth = dim_state, d_model, depth
        self.horizon, self.num_timesteps = horizon, num_timesteps
        self.in_proj = nn.Linear(dim_state, d_model)
        self.time_emb = TimestepEmbedding(num_timesteps, d_model)
        self.seed_emb = SeedEmbedding(dim_state, d_model)
        self.pos_enc = SinusoidalPositionalEncoding(d_model, max_len=max(max_len, horizon))
        self.blocks = nn.ModuleList([AdaLNBlock(d_model, heads, ff, dropout) for _ in range(depth)])
        self.final = AdaLNFinalLayer(d_model, dim_state)

    def condition(self, t: torch.Tensor, seed: torch.Tensor) -> torch.Tensor:
        """t (B,) long, seed (B, D) -> c (B, d)."""
        if t.dim() == 0:
            t = t.expand(seed.shape[0])
        return self.time_emb(t) + self.seed_emb(seed)  # (B, d)

    def embed(self, x_t: torch.Tensor, t: torch.Tensor, seed: torch.Tensor,
              cond_offset: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """x_t (B, N, D) -> (tokens (B, N, d), condition (B, d)); ``cond_offset`` (B, d), optional,
        is added to the condition (the finetuning adaptor, docs/adaptation.md)."""
        c = self.condition(t, seed)
        if cond_offset is not None:
            c = c + cond_offset
        return self.pos_enc(self.in_proj(x_t)), c

    def head(self, h: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        return self.final(h, c)  # (B, N, D)

    def forward_features(self, x_t: torch.Tensor, t: torch.Tensor,
                         seed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h, c = self.embed(x_t, t, seed)
        for block in self.blocks:
            h = block(h, c)  # (B, N, d)
        return h, c

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, seed: torch.Tensor) -> torch.Tensor:
        return self.head(*self.forward_features(x_t, t, seed))  # (B, N, D)
