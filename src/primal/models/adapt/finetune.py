"""Finetuning baseline adaptor (docs/adaptation.md): e_y is added to the condition (InContext: the
condition token; AdaLN: the modulating condition) and every parameter trains, the base's included.

The control embedding starts at zero, so the output equals the base model's at initialisation;
w = 0 is the (finetuned) model without control, which after training is no longer the base.
"""
from __future__ import annotations

import torch
from torch import nn

from primal.models.adapt.base import Adaptor


class FinetuneAdaptor(Adaptor):
    method = "finetune"
    frozen_base = False

    def __init__(self, base: nn.Module, control: nn.Module):
        super().__init__(base, control)
        base.requires_grad_(True)

    def controlled(self, x_t, t, seed, e: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        return self.run_stack(x_t, t, seed, None, cond_offset=w[:, None] * e)
