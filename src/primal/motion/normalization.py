"""Per-channel standardisation of states (docs/state.md#normalization): z = (x - mean) / std.

Off by default (the released models see raw states). When a model carries a
:class:`StateNormalizer` (``model.normalizer``), the diffusion runs on z: the noise then hides
every channel alike, where raw states bury the small ones (m/frame velocities, the pelvis's few
centimetres per frame) under unit noise at all but the last timesteps. The network's inputs
(x_t and the seed) and its output are in z; the sampler and the training module convert, so
everything outside them (rollout, guidance, metrics) keeps speaking raw states.
"""
from __future__ import annotations

import torch
from torch import nn

from primal.motion.layout import LAYOUT, StateLayout

MIN_STD = 1e-3  # the floor of a channel outside the state layout's groups (any other state size)
# The std floor per channel group, in physical units: a channel the training data barely varies is
# scaled as if it varied this much, so a real state that does move it stays within a few z (the states
# of the real clips stay within |z| <= 10: pipelines/corpus_coverage.py, docs/state.md#normalization).
STD_FLOORS = {"transl": 0.05,      # m
              "rotations": 0.2,    # 6D components (unitless; ~11 deg)
              "joints": 0.03,      # m
              "velocities": 0.035}  # m/frame (x vel_scale; 1.05 m/s)


def std_floor(layout: StateLayout = LAYOUT, vel_scale: float = 1.0) -> torch.Tensor:
    """(D,) the std floor of every channel of ``layout`` (:data:`STD_FLOORS`; velocities x ``vel_scale``)."""
    floor = torch.empty(layout.dim)
    floor[layout.transl] = STD_FLOORS["transl"]
    floor[layout.rot6d] = STD_FLOORS["rotations"]
    floor[layout.joints] = STD_FLOORS["joints"]
    floor[layout.vels] = STD_FLOORS["velocities"] * vel_scale
    return floor


class StateNormalizer(nn.Module):
    """Buffers ``mean`` and ``std`` (D,), pooled over the states of training windows; saved with
    the weights, so a checkpoint carries the statistics it was trained with."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    @torch.no_grad()
    def fit(self, mean: torch.Tensor, std: torch.Tensor, floor: torch.Tensor | float | None = None) -> None:
        """Set the statistics; ``std`` is raised to ``floor`` (default: :func:`std_floor` for a state of the
        layout's size, else :data:`MIN_STD`)."""
        if mean.shape != self.mean.shape or std.shape != self.std.shape:
            raise ValueError(f"expected statistics of shape {tuple(self.mean.shape)}, got {tuple(mean.shape)} "
                             f"and {tuple(std.shape)}")
        if not (torch.isfinite(mean).all() and torch.isfinite(std).all()):
            raise ValueError("state statistics are not finite")
        self.mean.copy_(mean)
        if floor is None:
            floor = std_floor() if std.shape[0] == LAYOUT.dim else MIN_STD
        self.std.copy_(torch.maximum(std, torch.as_tensor(floor, dtype=std.dtype)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Raw states (..., D) -> z."""
        return (x - self.mean) / self.std

    def inverse(self, z: torch.Tensor) -> torch.Tensor:
        """z (..., D) -> raw states."""
        return z * self.std + self.mean


def running_statistics(batches) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and std (D,) over every state of an iterable of state batches (B, N, D), in float64."""
    n, s, s2 = 0, None, None
    for x in batches:
        x = x.reshape(-1, x.shape[-1]).double()
        s = x.sum(0) if s is None else s + x.sum(0)
        s2 = x.square().sum(0) if s2 is None else s2 + x.square().sum(0)
        n += x.shape[0]
    if not n:
        raise ValueError("no states to compute statistics from")
    mean = s / n
    return mean.float(), (s2 / n - mean.square()).clamp_min(0).sqrt().float()


def normalizer_of(model) -> StateNormalizer | None:
    return getattr(model, "normalizer", None)
