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

Block-by-block use (adaptors, docs/adaptation.md): ``embed`` -> ``run_blocks`` -> ``head`` equals
``forward``; ``forward_features`` returns the token features before ``head``; ``run_blocks`` takes
an optional per-block hook that adaptors use to add their branch on either path.

Inference fast path (sampling speed, benchmarks/rollout.py): PyTorch's fused encoder-layer kernel
only takes ReLU/GELU, so with SiLU every ``TransformerEncoderLayer`` call runs its generic
Python path (mask canonicalisation, argument checks, separate Linear modules). In eval mode
without autograd (``torch.no_grad`` / ``torch.inference_mode``, as the sampler calls the model)
``forward_features`` instead runs the same pre-LN maths directly on the layers' parameters:
  h += out_proj(SDPA(split_heads(LN1(h) W_qkv^T + b_qkv)))
  h += W2^T SiLU(W1^T LN2(h) + b1) + b2
as flat (B*(N+1), d) matrix products; for small batches (<= 128 tokens) with the weights
transposed once into contiguous (in, out) copies (MKL's faster layout there: 30-50 % per matmul
at batch 1); on CPU, batches of more than 64 sequences run in chunks of 64. The copies are
cached and rebuilt whenever a parameter is replaced, modified in place or moved (checked by
identity, version counter and data pointer on every call), so optimizer steps, EMA updates and
``load_state_dict`` are always seen. Outputs equal the module
path up to float rounding (max abs difference ~2e-6 at paper size; checked on every run of
benchmarks/rollout.py). The module path is kept in training mode, with autograd on, under
autocast, when ``torch.backends.mha.get_fastpath_enabled()`` is False, when a block carries
hooks, and when ``fast_inference`` is False (the reference path, for benchmarks).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.modules import module as _module

from primal.models.embeddings import SeedEmbedding, SinusoidalPositionalEncoding, TimestepEmbedding


class InContextDenoiser(nn.Module):
    def __init__(self, dim_state: int = 267, d_model: int = 256, depth: int = 10, heads: int = 8,
                 ff: int = 2048, dropout: float = 0.1, horizon: int = 15, num_timesteps: int = 50,
                 max_len: int = 256):
        super().__init__()
        self.dim_state, self.d_model, self.depth = dim_state, d_model, depth
        self.horizon, self.num_timesteps = horizon, num_timesteps
        self.in_proj = nn.Linear(dim_state, d_model)
        self.time_emb = TimestepEmbedding(num_timesteps, d_model)
        self.seed_emb = SeedEmbedding(dim_state, d_model)
        self.pos_enc = SinusoidalPositionalEncoding(d_model, max_len=max(max_len, horizon + 1))
        self.blocks = nn.ModuleList([
            nn.TransformerEncoderLayer(d_model, heads, dim_feedforward=ff, dropout=dropout,
                                       activation=F.silu, batch_first=True, norm_first=True)
            for _ in range(depth)
        ])
        self.out_proj = nn.Linear(d_model, dim_state)
        self.fast_inference = True  # eval + no-autograd fast path (module docstring)
        self._packed: tuple | None = None  # (key, per-block transposed weights) of the fast path

    def condition(self, t: torch.Tensor, seed: torch.Tensor) -> torch.Tensor:
        """The condition token: t (B,) long, seed (B, D) -> (B, d)."""
        if t.dim() == 0:
            t = t.expand(seed.shape[0])
        return self.time_emb(t) + self.seed_emb(seed)  # (B, d)

    def embed(self, x_t: torch.Tensor, t: torch.Tensor, seed: torch.Tensor,
              cond_offset: torch.Tensor | None = None) -> torch.Tensor:
        """x_t (B, N, D), t (B,), seed (B, D) -> tokens (B, N+1, d), condition token first.
        ``cond_offset`` (B, d), optional: added to the condition token (the finetuning adaptor)."""
        h = self.in_proj(x_t)  # (B, N, d)
        c = self.condition(t, seed)  # (B, d)
        if cond_offset is not None:
            c = c + cond_offset
        h = torch.cat([c[:, None], h], dim=1)  # (B, N+1, d)
        return self.pos_enc(h)

    def head(self, h: torch.Tensor) -> torch.Tensor:
        """tokens (B, N+1, d) -> x0_hat (B, N, D)."""
        return self.out_proj(h[:, 1:])

    def forward_features(self, x_t: torch.Tensor, t: torch.Tensor, seed: torch.Tensor) -> torch.Tensor:
        return self.run_blocks(self.embed(x_t, t, seed))

    def run_blocks(self, h: torch.Tensor, block_hook=None) -> torch.Tensor:
        """tokens (B, N+1, d) -> tokens after all blocks, on the fast path when it applies.

        ``block_hook(i, h_in, h_out, rows) -> h`` (adaptors, primal.models.adapt): called after
        block i with its input and output (b, N+1, d) and the batch rows (a slice) they hold, on
        both paths; its result is the next block's input. None: the plain stack.
        """
        if self._use_fast_path(h):
            chunk = self.FAST_CPU_CHUNK
            if h.device.type == "cpu" and h.shape[0] > chunk:
                return torch.cat([self._blocks_fast(c, block_hook, slice(k, k + c.shape[0]))
                                  for k, c in zip(range(0, h.shape[0], chunk), h.split(chunk))])
            return self._blocks_fast(h, block_hook, slice(0, h.shape[0]))
        rows = slice(0, h.shape[0])
        for i, block in enumerate(self.blocks):
            h_out = block(h)  # (B, N+1, d)
            h = h_out if block_hook is None else block_hook(i, h, h_out, rows)
        return h

    # --- inference fast path (module docstring) ----------------------------------------------------
    def _use_fast_path(self, h: torch.Tensor) -> bool:
        if not getattr(self, "fast_inference", True) or self.training or torch.is_grad_enabled() or h.dim() != 3:
            return False
        if not torch.backends.mha.get_fastpath_enabled() or torch.is_autocast_enabled():
            return False
        if _module._global_forward_hooks or _module._global_forward_pre_hooks:
            return False
        for blk in self.blocks._modules.values():  # hooks anywhere in a block: keep the module path
            if blk._forward_hooks or blk._forward_pre_hooks:
                return False
            for sub in blk._modules.values():
                if sub._forward_hooks or sub._forward_pre_hooks:
                    return False
            out = blk._modules["self_attn"]._modules["out_proj"]
            if out._forward_hooks or out._forward_pre_hooks:
                return False
        return True

    @staticmethod
    def _block_params(blk: nn.Module) -> tuple[torch.Tensor, ...]:
        """The 12 tensors of one encoder layer the fast path reads, through the modules' own dicts
        (cheap: no ``nn.Module.__getattr__``): qkv W, b | out W, b | LN1 w, b | LN2 w, b | W1, b1 | W2, b2."""
        m = blk._modules
        sa, n1, n2, l1, l2 = m["self_attn"], m["norm1"]._parameters, m["norm2"]._parameters, \
            m["linear1"]._parameters, m["linear2"]._parameters
        out = sa._modules["out_proj"]._parameters
        sp = sa._parameters
        return (sp["in_proj_weight"], sp["in_proj_bias"], out["weight"], out["bias"], n1["weight"], n1["bias"],
                n2["weight"], n2["bias"], l1["weight"], l1["bias"], l2["weight"], l2["bias"])

    _TRANSPOSED = (0, 2, 8, 10)  # the weights used as contiguous transposed (in, out) copies

    def _fast_tensors(self) -> list[tuple[torch.Tensor, ...]]:
        """Per block, :meth:`_block_params` with the weights transposed and contiguous, cached.

        The parameters are looked up on every call; the cache is rebuilt when any of them is a
        different object, was modified in place (version counter: optimizer steps, EMA,
        ``load_state_dict``) or got new storage (data pointer: ``.to(device / dtype)``).
        """
        params = [self._block_params(blk) for blk in self.blocks._modules.values()]
        key = tuple((id(p), p._version, p.data_ptr()) for ps in params for p in ps)
        cached = getattr(self, "_packed", None)  # (absent on modules pickled before the fast path)
        if cached is None or cached[0] != key:
            with torch.no_grad():
                packed = [tuple(p.detach().t().contiguous() if j in self._TRANSPOSED else p.detach()
                                for j, p in enumerate(ps)) for ps in params]
            self._packed = (key, packed, params)  # params kept alive: their ids stay unique
        return self._packed[1]

    # up to this many tokens (B * (N+1)) a matmul on the contiguous transposed weight is faster
    # than F.linear's (out, in) layout (30-50 % at batch 1 with MKL); above it they are on par
    # and F.linear is kept
    FAST_TRANSPOSED_MAX_TOKENS = 128
    # on CPU, batches above this many sequences run in chunks of it, so that each chunk's
    # activations stay in cache (paper size, batch 256, 2 threads: 0.89 s per forward instead of 1.11)
    FAST_CPU_CHUNK = 64

    def _blocks_fast(self, h: torch.Tensor, block_hook=None, rows: slice | None = None) -> torch.Tensor:
        """All pre-LN encoder blocks in eval mode, on flat (B*L, d) tokens; h (B, L, d) -> (B, L, d)."""
        b, L, d = h.shape
        x = h.reshape(b * L, d)
        small = b * L <= self.FAST_TRANSPOSED_MAX_TOKENS
        blocks = self.blocks._modules.values()
        packed = self._fast_tensors() if small else [self._block_params(blk) for blk in blocks]

        def lin(y, w, bias):  # y W^T + b with W (out, in), or W^T (in, out) when small
            return torch.addmm(bias, y, w) if small else F.linear(y, w, bias)

        for i, (blk, (w_qkv, b_qkv, w_o, b_o, n1w, n1b, n2w, n2b, w_1, b_1, w_2, b_2)) in enumerate(zip(blocks, packed)):
            x_in = x
            sub = blk._modules
            nh = sub["self_attn"].num_heads
            y = F.layer_norm(x, (d,), n1w, n1b, sub["norm1"].eps)
            qkv = lin(y, w_qkv, b_qkv).view(b, L, 3, nh, d // nh).permute(2, 0, 3, 1, 4)
            a = F.scaled_dot_product_attention(qkv[0], qkv[1], qkv[2])  # (B, heads, L, d/heads)
            x = lin(a.transpose(1, 2).reshape(b * L, d), w_o, b_o).add_(x)  # residual 1
            y = F.layer_norm(x, (d,), n2w, n2b, sub["norm2"].eps)
            y = blk.activation(lin(y, w_1, b_1))
            x = lin(y, w_2, b_2).add_(x)  # residual 2
            if block_hook is not None:
                x = block_hook(i, x_in.view(b, L, d), x.view(b, L, d), rows).reshape(b * L, d)
        return x.view(b, L, d)

    def __getstate__(self):
        state = super().__getstate__() if hasattr(super(), "__getstate__") else self.__dict__.copy()
        state = dict(state)
        state["_packed"] = None  # a cache: never pickled or deep-copied
        return state

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, seed: torch.Tensor) -> torch.Tensor:
        return self.head(self.forward_features(x_t, t, seed))  # (B, N, D)
