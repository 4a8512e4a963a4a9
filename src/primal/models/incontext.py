"""InContext denoiser, the main PRIMAL model: x0_hat = G(x_t, t, seed) (docs/models.md).

  h   = Linear(267 -> d)(x_t)                                   (B, N, d)   N = 15 noisy states
  c   = TimestepEmbedding(t) + SeedEmbedding(seed)              (B, d)      one condition token
  h   = PE([c ; h])                                             (B, N+1, d) sinusoidal, all tokens
  h   = blocks(h)                                               10 pre-LN encoder layers, full attention
  out = Linear(d -> 267)(h[:, 1:])                              (B, N, D)   condition token dropped

Design choices, pinned by the paper's 13.49 M parameters (d = 256, 10 layers, 8 heads, FF 2048):
  - each block is ``torch.nn.TransformerEncoderLayer(norm_first=True, activation=silu,
    batch_first=True)``: attention-probability dropout, dropout after the attention output, after
    the FF activation and after the FF output (all 0.1); 1,315,072 parameters per layer;
  - time-embedding MLP of hidden width d (131,584 parameters; 4d would give 13.88 M in total);
  - the timestep and positional tables are fixed sinusoids (buffers), no final LayerNorm.
  Total: 68,608 (in) + 131,584 (time) + 68,608 (seed) + 10 x 1,315,072 + 68,619 (out) = 13,488,139.

History (``history`` H > 1, an option beyond the paper; docs/models.md#history): the condition is
the last H clean states (B, H, D), all in the seed's canonical frame, the seed last. The seed still
makes the condition token; the earlier states at ``history_stride`` steps back from it (H-1-s,
H-1-2s, ... >= 0) each make one more token, Linear(267 -> d)(state), placed between the condition
token and the noisy states, so the model sees whether the pace is changing:
  h   = PE([c ; past ; h])                                      (B, 1+P+N, d)
  out = Linear(d -> 267)(h[:, 1+P:])                            (B, N, D)

Block-by-block use (adaptors, docs/adaptation.md): ``embed`` -> ``run_blocks`` -> ``head`` equals
``forward``; ``forward_features`` returns the token features before ``head``; ``run_blocks`` takes
an optional per-block hook that adaptors use to add their branch on either path.

Inference fast path: in eval mode without autograd the blocks run through
:class:`primal.models.fast_encoder.FastEncoder` (the same pre-LN maths on the layers' parameters,
faster on CPUs; ``fast_inference = False`` keeps the module path, the reference for benchmarks).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from primal.models.embeddings import SeedEmbedding, SinusoidalPositionalEncoding, TimestepEmbedding
from primal.models.fast_encoder import FastEncoder


class InContextDenoiser(nn.Module):
    def __init__(self, dim_state: int = 267, d_model: int = 256, depth: int = 10, heads: int = 8,
                 ff: int = 2048, dropout: float = 0.1, horizon: int = 15, num_timesteps: int = 50,
                 max_len: int = 256, history: int = 1, history_stride: int = 1):
        super().__init__()
        if history < 1 or history_stride < 1:
            raise ValueError(f"history and history_stride must be >= 1, got {history} and {history_stride}")
        self.dim_state, self.d_model, self.depth = dim_state, d_model, depth
        self.horizon, self.num_timesteps = horizon, num_timesteps
        self.in_proj = nn.Linear(dim_state, d_model)
        self.time_emb = TimestepEmbedding(num_timesteps, d_model)
        self.seed_emb = SeedEmbedding(dim_state, d_model)
        self.history, self.history_stride = history, history_stride
        self.past = list(range(history - 1 - history_stride, -1, -history_stride))[::-1]  # oldest first
        self.cond_tokens = 1 + len(self.past)
        if self.past:
            self.past_emb = SeedEmbedding(dim_state, d_model)
        self.pos_enc = SinusoidalPositionalEncoding(d_model, max_len=max(max_len, horizon + self.cond_tokens))
        self.blocks = nn.ModuleList([
            nn.TransformerEncoderLayer(d_model, heads, dim_feedforward=ff, dropout=dropout,
                                       activation=F.silu, batch_first=True, norm_first=True)
            for _ in range(depth)
        ])
        self.out_proj = nn.Linear(d_model, dim_state)
        self.fast_inference = True  # eval + no-autograd fast path (module docstring)
        self.fast = FastEncoder()

    def condition(self, t: torch.Tensor, seed: torch.Tensor) -> torch.Tensor:
        """The condition token: t (B,) long, seed (B, D) -> (B, d)."""
        if t.dim() == 0:
            t = t.expand(seed.shape[0])
        return self.time_emb(t) + self.seed_emb(seed)  # (B, d)

    def embed(self, x_t: torch.Tensor, t: torch.Tensor, seed: torch.Tensor,
              cond_offset: torch.Tensor | None = None) -> torch.Tensor:
        """x_t (B, N, D), t (B,), seed (B, D) (the history (B, H, D) when H > 1) -> tokens
        (B, 1+P+N, d), condition token first. ``cond_offset`` (B, d), optional: added to the condition
        token (the finetuning adaptor)."""
        if (seed.dim() == 3) != (self.history > 1) or (seed.dim() == 3 and seed.shape[1] != self.history):
            raise ValueError(f"a model of history {self.history} takes a condition of shape "
                             f"{'(B, D)' if self.history == 1 else f'(B, {self.history}, D)'}, got {tuple(seed.shape)}")
        last = seed if seed.dim() == 2 else seed[:, -1]
        c = self.condition(t, last)  # (B, d)
        if cond_offset is not None:
            c = c + cond_offset
        tokens = [c[:, None]]
        if self.past:
            tokens.append(self.past_emb(seed[:, self.past]))  # (B, P, d)
        h = torch.cat([*tokens, self.in_proj(x_t)], dim=1)  # (B, 1+P+N, d)
        return self.pos_enc(h)

    def head(self, h: torch.Tensor) -> torch.Tensor:
        """tokens (B, 1+P+N, d) -> x0_hat (B, N, D)."""
        return self.out_proj(h[:, self.cond_tokens:])

    def forward_features(self, x_t: torch.Tensor, t: torch.Tensor, seed: torch.Tensor) -> torch.Tensor:
        return self.run_blocks(self.embed(x_t, t, seed))

    def run_blocks(self, h: torch.Tensor, block_hook=None) -> torch.Tensor:
        """tokens (B, N+1, d) -> tokens after all blocks, on the fast path when it applies.

        ``block_hook(i, h_in, h_out, rows) -> h`` (adaptors): called after block i with its input
        and output (b, N+1, d) and the batch rows (a slice) they hold, on both paths; its result is
        the next block's input. None: the plain stack.
        """
        if self.fast_inference and self.fast.applies(self.blocks, h):
            return self.fast(self.blocks, h, block_hook)
        rows = slice(0, h.shape[0])
        for i, block in enumerate(self.blocks):
            h_out = block(h)  # (B, N+1, d)
            h = h_out if block_hook is None else block_hook(i, h, h_out, rows)
        return h

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, seed: torch.Tensor) -> torch.Tensor:
        return self.head(self.forward_features(x_t, t, seed))  # (B, N, D)
