"""What every adaptor shares (docs/adaptation.md): a base denoiser, a control embedding, the
block-stack runner with a per-block hook, and the sampler interface.

``adaptor(x_t, t, seed, y=None, w=1.0) -> x0_hat``: y = None (or w = 0 for every row) is the
plain base model's forward, exactly; otherwise ``w`` (a number or a (B,) tensor) scales the
control per row, so that classifier-free guidance runs both branches as one batch
(primal.models.adapt.guided).
"""
from __future__ import annotations

import copy

import torch
from torch import nn

from primal.models.adaln import AdaLNDenoiser
from primal.models.incontext import InContextDenoiser


def base_kind(base: nn.Module) -> str:
    if isinstance(base, InContextDenoiser):
        return "incontext"
    if isinstance(base, AdaLNDenoiser):
        return "adaln"
    raise TypeError(f"adaptors wrap an InContext or AdaLN denoiser, got {type(base).__name__}")


class Adaptor(nn.Module):
    """Base class: subclasses set ``method``, ``frozen_base`` and implement :meth:`controlled`."""

    method = ""
    frozen_base = True

    def __init__(self, base: nn.Module, control: nn.Module):
        super().__init__()
        if getattr(base, "history", 1) != 1:
            raise ValueError(f"adaptors control a base conditioned on the seed alone (history 1), "
                             f"got a base of history {base.history}")
        self.base_kind = base_kind(base)
        self.base = base
        self.control = control
        if self.frozen_base:
            base.requires_grad_(False)
            base.eval()

    # the sampler's / rollout's view of the model is the base's
    @property
    def horizon(self) -> int:
        return self.base.horizon

    @property
    def dim_state(self) -> int:
        return self.base.dim_state

    @property
    def d_model(self) -> int:
        return self.base.d_model

    @property
    def normalizer(self):
        return getattr(self.base, "normalizer", None)

    def train(self, mode: bool = True):
        super().train(mode)
        if self.frozen_base:
            self.base.eval()  # frozen: its dropout stays off, its outputs stay the base model's
        return self

    def trainable_state(self) -> dict[str, torch.Tensor]:
        """The weights that adaptation changes (what an adaptor checkpoint stores)."""
        names = {n for n, p in self.named_parameters() if p.requires_grad}
        return {k: v for k, v in self.state_dict().items() if k in names}

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, seed: torch.Tensor, y=None, w=1.0) -> torch.Tensor:
        if y is None:
            return self.base(x_t, t, seed)
        w = torch.as_tensor(w, dtype=x_t.dtype, device=x_t.device).expand(x_t.shape[0])  # (B,)
        if not bool(w.any()):
            return self.base(x_t, t, seed)
        return self.controlled(x_t, t, seed, self.control(y), w)

    def controlled(self, x_t, t, seed, e: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """x0_hat with control embedding e (B, d) at strength w (B,)."""
        raise NotImplementedError

    def run_stack(self, x_t, t, seed, hook_factory, cond_offset=None) -> torch.Tensor:
        """The base model's forward with ``hook_factory(ctrl_call)`` hooked after every block.

        The hook is ``hook(i, h_in, h_out, rows) -> h`` (InContextDenoiser.run_blocks); ``ctrl_call
        (block, x, rows)`` runs a copied block on tokens x of batch ``rows`` (AdaLN blocks also take
        the condition). InContext keeps its inference fast path; AdaLN has none.
        """
        base = self.base
        if self.base_kind == "incontext":
            h = base.embed(x_t, t, seed, cond_offset)
            hook = hook_factory(lambda blk, x, rows: blk(x)) if hook_factory else None
            return base.head(base.run_blocks(h, hook))
        h, c = base.embed(x_t, t, seed, cond_offset)
        hook = hook_factory(lambda blk, x, rows: blk(x, c[rows])) if hook_factory else None
        rows = slice(0, h.shape[0])
        for i, block in enumerate(base.blocks):
            h_out = block(h, c)
            h = h_out if hook is None else hook(i, h, h_out, rows)
        return base.head(h, c)


def zero_linear(d: int) -> nn.Linear:
    lin = nn.Linear(d, d)
    nn.init.zeros_(lin.weight)
    nn.init.zeros_(lin.bias)
    return lin


class CopiedStackAdaptor(Adaptor):
    """An adaptor with a trainable copy Ctrl_i of every base block and a zero Linear Zero_i after it
    (ControlNet, OmniControlNet): at initialisation its output is the base model's, exactly."""

    def __init__(self, base: nn.Module, control: nn.Module):
        super().__init__(base, control)
        self.ctrl = nn.ModuleList([copy.deepcopy(blk).requires_grad_(True) for blk in base.blocks])
        self.zero = nn.ModuleList([zero_linear(base.d_model) for _ in base.blocks])
