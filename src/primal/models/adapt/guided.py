"""An adaptor bound to a control, with classifier-free guidance: the sampler's model.

  x0 = x0(w=0) + gamma (x0(w=1) - x0(w=0))

computed as ONE batched forward of 2B rows (the first B at w = 0, the last B at w = 1). w = 0 is
the frozen base model (the ControlNet adaptors add exactly nothing there), so gamma = 0 returns
the base model's output; gamma = 1 is the conditional model and runs only its B rows (the same
value, half the work). ``y`` is fixed per rollout segment by the conditioners of
primal.models.adapt.conditioners.
"""
from __future__ import annotations

import torch
from torch import nn


class GuidedAdaptor(nn.Module):
    """``model(x_t, t, seed) -> x0_hat`` of ``adaptor`` under control ``y`` (B rows or one for all)."""

    def __init__(self, adaptor: nn.Module, y, gamma: float = 1.0):
        super().__init__()
        self.adaptor = adaptor
        self.y = y
        self.gamma = float(gamma)

    horizon = property(lambda self: self.adaptor.horizon)
    dim_state = property(lambda self: self.adaptor.dim_state)
    normalizer = property(lambda self: self.adaptor.normalizer)

    def _rows(self, b: int, device) -> torch.Tensor:
        y = torch.as_tensor(self.y, device=device)
        if y.dim() == 0 or (y.dim() == 1 and y.shape[0] == 2 and y.is_floating_point()):
            y = y.expand(b, *y.shape)  # one label / one 2-d target for every row
        if y.shape[0] != b:
            raise ValueError(f"control has {y.shape[0]} rows for a batch of {b}")
        return y

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, seed: torch.Tensor) -> torch.Tensor:
        if self.gamma == 0.0:
            return self.adaptor(x_t, t, seed)
        b = x_t.shape[0]
        y = self._rows(b, x_t.device)
        if self.gamma == 1.0:
            return self.adaptor(x_t, t, seed, y, 1.0)
        if t.dim() == 0:
            t = t.expand(b)
        w = torch.cat([torch.zeros(b), torch.ones(b)]).to(x_t)
        out = self.adaptor(torch.cat([x_t, x_t]), torch.cat([t, t]), torch.cat([seed, seed]),
                           torch.cat([y, y]), w)
        uncond, cond = out[:b], out[b:]
        return uncond + self.gamma * (cond - uncond)
