"""Control embeddings e_y of the adaptors (docs/adaptation.md).

  action  y = label index (B,) long          e_y = Embedding(num_actions, d)(y)
  target  y = canonical pelvis XZ (B, 2), m   e_y = Linear(2 -> d)(g(y)),  g(x) = 2 (1 - e^{-|x|}) x / |x|

g squashes any distance into a vector of length < 2 with the direction kept; at x = 0 it is the
limit 2x (g is smooth there: 2 (1 - e^{-r}) / r -> 2 as r -> 0). ``zero_init`` starts e_y at 0
(the finetuning baseline adds e_y straight to the condition, so it must start at 0 for the
adapted model to equal the base model at initialisation); it still trains.
"""
from __future__ import annotations

import torch
from torch import nn

SMALL_RADIUS = 1e-6  # m: below it g(x) uses its Taylor expansion x (2 - |x|)


def rescale_target(x: torch.Tensor) -> torch.Tensor:
    """g(x) = 2 (1 - exp(-|x|)) x / |x| for x (..., 2); finite (value and gradient) at x = 0 and
    for any finite x (|x| by hypot: no overflow)."""
    if x.shape[-1] != 2:
        raise ValueError(f"rescale_target expects (..., 2) XZ offsets, got shape {tuple(x.shape)}")
    r0 = torch.hypot(x[..., :1], x[..., 1:]).detach()
    near = r0 <= SMALL_RADIUS
    xs = torch.where(near, torch.ones_like(x), x)  # keeps NaN out of hypot's gradient at 0
    r = torch.hypot(xs[..., :1], xs[..., 1:])
    factor = torch.where(near, 2.0 - r0, -2.0 * torch.expm1(-r) / r)
    return x * factor


class ActionControl(nn.Module):
    """labels (B,) long in [0, num_actions) -> e_y (B, d)."""

    kind = "action"

    def __init__(self, d_model: int, num_actions: int, zero_init: bool = False):
        super().__init__()
        self.num_actions = num_actions
        self.embedding = nn.Embedding(num_actions, d_model)
        if zero_init:
            nn.init.zeros_(self.embedding.weight)

    def forward(self, y: torch.Tensor) -> torch.Tensor:
        y = torch.as_tensor(y, device=self.embedding.weight.device).long().reshape(-1)
        if bool(((y < 0) | (y >= self.num_actions)).any()):
            raise ValueError(f"action labels must be in [0, {self.num_actions}), got {y.tolist()}")
        return self.embedding(y)


class TargetControl(nn.Module):
    """canonical target XZ (B, 2) in m -> e_y (B, d) = Linear(2 -> d)(g(y))."""

    kind = "target"

    def __init__(self, d_model: int, zero_init: bool = False):
        super().__init__()
        self.proj = nn.Linear(2, d_model)
        if zero_init:
            nn.init.zeros_(self.proj.weight)
            nn.init.zeros_(self.proj.bias)

    def forward(self, y: torch.Tensor) -> torch.Tensor:
        y = torch.as_tensor(y, dtype=self.proj.weight.dtype, device=self.proj.weight.device)
        if y.shape[-1] != 2:
            raise ValueError(f"target control expects canonical XZ (B, 2), got shape {tuple(y.shape)}")
        return self.proj(rescale_target(y.reshape(-1, 2)))


CONTROLS = ("action", "target")


def build_control(kind: str, d_model: int, num_actions: int = 5, zero_init: bool = False) -> nn.Module:
    if kind == "action":
        return ActionControl(d_model, num_actions, zero_init)
    if kind == "target":
        return TargetControl(d_model, zero_init)
    raise ValueError(f"unknown control {kind!r}; expected one of {list(CONTROLS)}")
