"""A faster inference path for stacks of PyTorch pre-LN encoder layers (sampling speed, benchmarks/rollout.py).

PyTorch's fused encoder-layer kernel only takes ReLU/GELU, so with SiLU every
``nn.TransformerEncoderLayer`` call runs its generic Python path (mask canonicalisation, argument
checks, separate Linear modules). In eval mode without autograd (``torch.no_grad`` /
``torch.inference_mode``, as the sampler calls the model) :class:`FastEncoder` runs the same
pre-LN maths directly on the layers' parameters:
  h += out_proj(SDPA(split_heads(LN1(h) W_qkv^T + b_qkv)))
  h += W2^T act(W1^T LN2(h) + b1) + b2
as flat (B*L, d) matrix products; for small batches (<= 128 tokens) with the weights transposed
once into contiguous (in, out) copies (MKL's faster layout there: 30-50 % per matmul at batch 1);
on CPU, batches of more than 64 sequences run in chunks of 64. The copies are cached and rebuilt
whenever a parameter is replaced, modified in place or moved (checked by identity, version counter
and data pointer on every call), so optimizer steps, EMA updates and ``load_state_dict`` are always
seen. Outputs equal the module path up to float rounding (max abs difference ~2e-6 at paper size;
checked on every run of benchmarks/rollout.py).

It only takes what it can reproduce exactly: standard ``nn.TransformerEncoderLayer`` blocks with
``norm_first=True`` and ``batch_first=True``, without hooks, in eval mode, with autograd off, no
autocast and ``torch.backends.mha.get_fastpath_enabled()``; anything else (a changed block
included) runs the modules themselves, so a block is never implemented twice by accident.

It is also what an ONNX export traces (:mod:`primal.models.onnx_runtime`; under tracing the
``mha`` fast-path switch, which the export turns off for PyTorch's own fused kernels, does not
apply): its shapes are constants except the batch (``-1``), so the graph has no shape arithmetic,
where ``nn.MultiheadAttention``'s Python path traces to ~50 shape nodes per block (a third of an
int8 step at batch 1).
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.modules import module as _module


def _no_hooks(m: nn.Module) -> bool:
    return not (m._forward_hooks or m._forward_pre_hooks)


def _params(blk: nn.Module) -> tuple[torch.Tensor, ...]:
    """The 12 tensors of one encoder layer the fast path reads, through the modules' own dicts
    (cheap: no ``nn.Module.__getattr__``): qkv W, b | out W, b | LN1 w, b | LN2 w, b | W1, b1 | W2, b2."""
    m = blk._modules
    sa, n1, n2, l1, l2 = m["self_attn"], m["norm1"]._parameters, m["norm2"]._parameters, \
        m["linear1"]._parameters, m["linear2"]._parameters
    out = sa._modules["out_proj"]._parameters
    sp = sa._parameters
    return (sp["in_proj_weight"], sp["in_proj_bias"], out["weight"], out["bias"], n1["weight"], n1["bias"],
            n2["weight"], n2["bias"], l1["weight"], l1["bias"], l2["weight"], l2["bias"])


class FastEncoder:
    """Runs an ``nn.ModuleList`` of pre-LN encoder layers on tokens (B, L, d) (module docstring)."""

    # up to this many tokens (B * L) a matmul on the contiguous transposed weight is faster than
    # F.linear's (out, in) layout (30-50 % at batch 1 with MKL); above it they are on par and
    # F.linear is kept
    TRANSPOSED_MAX_TOKENS = 128
    # on CPU, batches above this many sequences run in chunks of it, so that each chunk's
    # activations stay in cache (paper size, batch 256, 2 threads: 0.89 s per forward instead of 1.11)
    CPU_CHUNK = 64
    _TRANSPOSED = (0, 2, 8, 10)  # the weights used as contiguous transposed (in, out) copies

    def __init__(self) -> None:
        self._packed: tuple | None = None  # (key, per-block transposed weights, params) cache

    def __getstate__(self) -> dict:
        return {"_packed": None}  # a cache: never pickled or deep-copied

    def __setstate__(self, state: dict) -> None:
        self._packed = None

    def clear(self) -> None:
        """Drop the transposed copies (an ONNX export then traces them from the parameters, so they
        become the graph's weight initializers rather than anonymous constants)."""
        self._packed = None

    def applies(self, blocks: nn.ModuleList, h: torch.Tensor) -> bool:
        """Whether the fast path reproduces ``blocks`` on ``h`` here (module docstring)."""
        if blocks.training or torch.is_grad_enabled() or h.dim() != 3:
            return False
        if torch.is_autocast_enabled():
            return False
        if not torch.backends.mha.get_fastpath_enabled() and not torch.jit.is_tracing():
            return False
        if _module._global_forward_hooks or _module._global_forward_pre_hooks:
            return False
        for blk in blocks._modules.values():
            if type(blk) is not nn.TransformerEncoderLayer or not blk.norm_first or not blk.self_attn.batch_first:
                return False
            if not _no_hooks(blk) or not all(_no_hooks(sub) for sub in blk._modules.values()):
                return False
            if not _no_hooks(blk._modules["self_attn"]._modules["out_proj"]):
                return False
        return True

    def __call__(self, blocks: nn.ModuleList, h: torch.Tensor, block_hook=None) -> torch.Tensor:
        """All blocks on tokens h (B, L, d) -> (B, L, d); call only where :meth:`applies`.

        ``block_hook(i, h_in, h_out, rows) -> h``: called after block i with its input and output
        (b, L, d) and the batch rows (a slice) they hold; its result is the next block's input."""
        n = h.shape[0]
        if h.device.type == "cpu" and n > self.CPU_CHUNK:
            return torch.cat([self._run(blocks, c, block_hook, slice(k, k + c.shape[0]))
                              for k, c in zip(range(0, n, self.CPU_CHUNK), h.split(self.CPU_CHUNK))])
        return self._run(blocks, h, block_hook, slice(0, n))

    def _transposed(self, blocks: nn.ModuleList) -> list[tuple[torch.Tensor, ...]]:
        """Per block, :func:`_params` with the weights transposed and contiguous, cached.

        The parameters are looked up on every call; the cache is rebuilt when any of them is a
        different object, was modified in place (version counter: optimizer steps, EMA,
        ``load_state_dict``) or got new storage (data pointer: ``.to(device / dtype)``).
        """
        params = [_params(blk) for blk in blocks._modules.values()]
        key = tuple((id(p), p._version, p.data_ptr()) for ps in params for p in ps)
        if self._packed is None or self._packed[0] != key:
            with torch.no_grad():
                packed = [tuple(p.detach().t().contiguous() if j in self._TRANSPOSED else p.detach()
                                for j, p in enumerate(ps)) for ps in params]
            self._packed = (key, packed, params)  # params kept alive: their ids stay unique
        return self._packed[1]

    def _run(self, blocks: nn.ModuleList, h: torch.Tensor, block_hook=None, rows: slice | None = None) -> torch.Tensor:
        b, L, d = (int(n) for n in h.shape)  # traced: constants, and -1 below keeps the batch dynamic
        x = h.reshape(-1, d)
        small = b * L <= self.TRANSPOSED_MAX_TOKENS
        layers = blocks._modules.values()
        packed = self._transposed(blocks) if small else [_params(blk) for blk in layers]

        def lin(y, w, bias):  # y W^T + b with W (out, in), or W^T (in, out) when small
            return torch.addmm(bias, y, w) if small else F.linear(y, w, bias)

        for i, (blk, (w_qkv, b_qkv, w_o, b_o, n1w, n1b, n2w, n2b, w_1, b_1, w_2, b_2)) in enumerate(zip(layers, packed)):
            x_in = x
            sub = blk._modules
            nh = sub["self_attn"].num_heads
            y = F.layer_norm(x, (d,), n1w, n1b, sub["norm1"].eps)
            qkv = lin(y, w_qkv, b_qkv).view(-1, L, 3, nh, d // nh).permute(2, 0, 3, 1, 4)
            # (B, heads, L, d/heads); the scale given (SDPA's own, bit for bit) is a constant when traced
            a = F.scaled_dot_product_attention(qkv[0], qkv[1], qkv[2], scale=1.0 / math.sqrt(d // nh))
            x = lin(a.transpose(1, 2).reshape(-1, d), w_o, b_o).add_(x)  # residual 1
            y = F.layer_norm(x, (d,), n2w, n2b, sub["norm2"].eps)
            y = blk.activation(lin(y, w_1, b_1))
            x = lin(y, w_2, b_2).add_(x)  # residual 2
            if block_hook is not None:
                x = block_hook(i, x_in.view(-1, L, d), x.view(-1, L, d), rows).reshape(-1, d)
        return x.view(-1, L, d)
