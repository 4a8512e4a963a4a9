"""Control errors: velocity, facing and target errors on the ground plane."""
from __future__ import annotations

from typing import Any

import torch

from primal.body.skeleton import PELVIS
from primal.eval.metrics.config import MetricConfig, MetricResult, _horizontal, _joint_batch, _result, _to_tensor


# ----------------------------------------------------------------------------------------------
# control errors
# ----------------------------------------------------------------------------------------------

def _planar_track(x: Any, cfg: MetricConfig, joint: int | None) -> torch.Tensor:
    """(B, T, 22, 3) / (T, 22, 3) joints, or (B, T, 2) / (T, 2) ground (x, z) positions -> (B, T, 2).
    ``joint=None`` averages all joints."""
    t = _to_tensor(x).to(torch.float64)
    if t.shape[-1] == 2:
        if t.dim() == 2:
            t = t.unsqueeze(0)
        if t.dim() != 3:
            raise ValueError(f"planar positions must be (B, T, 2) or (T, 2), got {tuple(t.shape)}")
        return t
    j = _joint_batch(t)
    pts = j.mean(dim=2) if joint is None else j[:, :, joint]
    return _horizontal(pts, cfg)


def _goal(goal: Any, batch: int, name: str) -> torch.Tensor:
    g = _to_tensor(goal).to(torch.float64)
    if g.shape[-1] != 2 or g.dim() > 2:
        raise ValueError(f"{name} must be (2,) or (B, 2) ground (x, z) values, got {tuple(g.shape)}")
    g = g.reshape(-1, 2)
    if g.shape[0] not in (1, batch):
        raise ValueError(f"{name} has {g.shape[0]} rows for a batch of {batch}")
    return g.expand(batch, 2)


def velocity_error(pelvis_xz_or_joints: Any, goal_velocity_xz_m_per_s: Any,
                   start_frame: int | None = None, cfg: MetricConfig | None = None,
                   joint: int | None = PELVIS) -> MetricResult:
    """|| mean horizontal velocity from ``start_frame`` on - goal || in m/s (package docstring).

    ``pelvis_xz_or_joints``: joints (B, T, 22, 3) / (T, 22, 3) or ground positions (B, T, 2) / (T, 2)
    in (x, z) order; ``goal_velocity_xz_m_per_s``: (2,) or (B, 2). ``start_frame`` defaults to
    ``cfg.control_start_frame`` (30). ``joint``: which joint is tracked (None = mean of all)."""
    cfg = cfg or MetricConfig()
    s = cfg.control_start_frame if start_frame is None else int(start_frame)
    p = _planar_track(pelvis_xz_or_joints, cfg, joint)
    if p.shape[1] < s + 2:
        raise ValueError(f"velocity_error from frame {s} needs at least {s + 2} frames, got {p.shape[1]}")
    mean_v = (p[:, -1] - p[:, s]) * cfg.fps / (p.shape[1] - 1 - s)
    err = (mean_v - _goal(goal_velocity_xz_m_per_s, p.shape[0], "goal velocity")).norm(dim=-1)
    return _result(err)


def facing_directions(joints: Any, cfg: MetricConfig | None = None) -> torch.Tensor:
    """Unit ground facing directions (B, T, 2) in (x, z) from the hips (package docstring)."""
    cfg = cfg or MetricConfig()
    j = _joint_batch(joints)
    x = j[:, :, cfg.left_hip] - j[:, :, cfg.right_hip]
    x = x.clone()
    x[..., cfg.up_axis] = 0.0
    x = x / x.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    up = torch.zeros(3, dtype=x.dtype)
    up[cfg.up_axis] = 1.0
    z = torch.cross(x, up.expand_as(x), dim=-1)
    return _horizontal(z, cfg)


def facing_error(joints: Any, goal_dir: Any, start_frame: int | None = None,
                 cfg: MetricConfig | None = None, mode: str = "angle") -> MetricResult:
    """Mean facing error over frames ``start_frame``..T-1 (package docstring).

    ``goal_dir``: ground direction (x, z), (2,) or (B, 2), any non-zero length (normalised here).
    ``mode="angle"``: mean unsigned angle in radians; ``mode="l2"``: mean || z - r_goal ||."""
    cfg = cfg or MetricConfig()
    if mode not in ("angle", "l2"):
        raise ValueError(f"mode must be 'angle' or 'l2', got {mode!r}")
    s = cfg.control_start_frame if start_frame is None else int(start_frame)
    z = facing_directions(joints, cfg)
    if z.shape[1] <= s:
        raise ValueError(f"facing_error from frame {s} needs more than {s} frames, got {z.shape[1]}")
    z = z[:, s:]
    r = _goal(goal_dir, z.shape[0], "goal direction")
    r = r / r.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    r = r.unsqueeze(1)
    if mode == "l2":
        per_frame = (z - r).norm(dim=-1)
    else:
        cross = z[..., 0] * r[..., 1] - z[..., 1] * r[..., 0]
        dot = (z * r).sum(dim=-1)
        per_frame = torch.atan2(cross.abs(), dot)
    return _result(per_frame.mean(dim=1), per_frame)


def target_error(joints: Any, offset_xz: Any, cfg: MetricConfig | None = None,
                 joint: int | None = PELVIS) -> MetricResult:
    """min over frames of || p(t) - p(0) - offset || in metres (pelvis on the ground plane).

    ``joints``: (B, T, 22, 3) / (T, 22, 3) or ground positions (B, T, 2) / (T, 2);
    ``offset_xz``: (2,) or (B, 2) world (x, z) offset from the start position."""
    cfg = cfg or MetricConfig()
    p = _planar_track(joints, cfg, joint)
    off = _goal(offset_xz, p.shape[0], "offset").unsqueeze(1)
    d = (p - p[:, :1] - off).norm(dim=-1)                          # (B, T)
    return _result(d.min(dim=1).values, d)
