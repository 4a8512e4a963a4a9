"""The metrics' settings (:class:`MetricConfig`), their result record (:class:`MetricResult`) and
the input handling they share (joint batches, ragged lists, heights and ground-plane axes)."""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch

from primal.body.skeleton import FEET, LEFT_HIP, PELVIS, RIGHT_HIP
from primal.motion.layout import FPS


# ----------------------------------------------------------------------------------------------
# configuration and results
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class MetricConfig:
    """Every threshold and index used by the metrics (docs/evaluation.md defaults)."""

    fps: float = FPS
    up_axis: int = 1                      # Y-up world
    floor_height: float = 0.0             # heights are measured from here (m)
    foot_joints: tuple[int, ...] = FEET   # (10, 11): left_foot, right_foot
    pelvis_joint: int = PELVIS
    left_hip: int = LEFT_HIP
    right_hip: int = RIGHT_HIP
    # ASR (PRIMAL)
    contact_height: float = 0.05          # |h| < this: foot low (m)
    skate_speed: float = 0.15             # horizontal speed > this: foot sliding (m/s)
    # ASR, GMD/OmniControl variant
    gmd_contact_height: float = 0.05      # h < this: foot in contact (m)
    gmd_skate_speed: float = 0.5          # window-averaged horizontal speed > this (m/s)
    gmd_window: int = 5                   # frames in the centred moving average
    # ANCR
    penetration_height: float = -0.05     # lowest joint below this: collision (m)
    # control errors
    control_start_frame: int = 30         # errors measured from this frame on

    def __post_init__(self) -> None:
        if self.up_axis not in (0, 1, 2):
            raise ValueError(f"up_axis must be 0, 1 or 2, got {self.up_axis}")
        if self.fps <= 0:
            raise ValueError(f"fps must be positive, got {self.fps}")
        if self.gmd_window < 1:
            raise ValueError(f"gmd_window must be >= 1, got {self.gmd_window}")
        object.__setattr__(self, "foot_joints", tuple(int(j) for j in self.foot_joints))

    @property
    def horizontal_axes(self) -> tuple[int, int]:
        return tuple(a for a in range(3) if a != self.up_axis)  # type: ignore[return-value]

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["foot_joints"] = list(self.foot_joints)
        return d


@dataclass
class MetricResult:
    """``values``: one float64 value per sequence (B,); ``mean``: their mean; ``frames``: optional
    per-frame detail (B, T') for equal-length batches (skating / colliding flags, distances)."""

    values: torch.Tensor
    mean: float
    frames: torch.Tensor | None = field(default=None, repr=False)

    def __float__(self) -> float:
        return self.mean


def _result(values: torch.Tensor, frames: torch.Tensor | None = None) -> MetricResult:
    values = values.detach().to("cpu", torch.float64).reshape(-1)
    return MetricResult(values=values, mean=float(values.mean()) if values.numel() else float("nan"),
                        frames=None if frames is None else frames.detach().cpu())


def _to_tensor(x: Any) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x.detach()
    return torch.as_tensor(np.asarray(x))


def _joint_batch(joints: Any) -> torch.Tensor:
    j = _to_tensor(joints).to(torch.float64)
    if j.dim() == 3:
        j = j.unsqueeze(0)
    if j.dim() != 4 or j.shape[-1] != 3:
        raise ValueError(f"joints must be (B, T, J, 3) or (T, J, 3), got {tuple(j.shape)}")
    return j


def _is_ragged(x: Any) -> bool:
    return isinstance(x, (list, tuple)) and len(x) > 0 and not isinstance(x[0], (int, float))


def _ragged(fn: Callable[..., MetricResult], seqs: Sequence[Any], *args: Any,
            **kwargs: Any) -> MetricResult:
    vals = [fn(s, *args, **kwargs).values for s in seqs]
    return _result(torch.cat(vals))


def _heights(j: torch.Tensor, cfg: MetricConfig) -> torch.Tensor:
    return j[..., cfg.up_axis] - cfg.floor_height


def _horizontal(j: torch.Tensor, cfg: MetricConfig) -> torch.Tensor:
    return j[..., list(cfg.horizontal_axes)]


def _need_frames(j: torch.Tensor, n: int, name: str) -> None:
    if j.shape[1] < n:
        raise ValueError(f"{name} needs at least {n} frames, got {j.shape[1]}")
