"""Exponential moving average of model weights (docs/diffusion.md: decay 0.999, from 5% of training)."""
from __future__ import annotations

import copy

import torch
from torch import nn


class EMA(nn.Module):
    """Holds an averaged copy of ``model``; part of the owner's state dict, so it resumes exactly.

    Before ``start_step`` the copy tracks the weights exactly; afterwards each ``update`` does
    ema <- decay * ema + (1 - decay) * param (buffers are copied). The copy is never run while
    training (its train / eval mode follows the owner's, so Lightning sees no module left in eval
    mode); sampling takes it through ``MotorModule.denoiser``, which puts it in eval mode.
    """

    def __init__(self, model: nn.Module, decay: float = 0.999, start_step: int = 0) -> None:
        super().__init__()
        self.model = copy.deepcopy(model).requires_grad_(False)
        self.decay, self.start_step = decay, start_step

    @torch.no_grad()
    def update(self, model: nn.Module, step: int) -> None:
        d = self.decay if step >= self.start_step else 0.0
        for e, p in zip(self.model.parameters(), model.parameters()):
            e.lerp_(p.detach(), 1.0 - d)
        for e, b in zip(self.model.buffers(), model.buffers()):
            e.copy_(b)
