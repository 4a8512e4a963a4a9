"""World <-> canonical frame of a window (docs/state.md), for params, joints and velocities.

The canonical frame of a window is fixed by frame 0: origin t_c = pelvis (joint 0) in 3-D;
x = left hip - right hip with the vertical part removed, normalised; y = world up; z = x cross y
(forward). R_c = [x | y | z] (columns) is a pure yaw. World -> canonical:
  R_root <- R_c^T R_root,  J <- R_c^T (J - t_c),  v <- R_c^T v,
  transl <- R_c^T (transl + P(beta) - t_c) - P(beta)
where P(beta) is the pelvis rest position (the root rotates about it).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from primal.body.skeleton import LEFT_HIP, PELVIS, RIGHT_HIP

@dataclass
class Frame:
    """A rigid frame: rotation (..., 3, 3) (canonical -> world) and origin (..., 3) in world."""

    rot: torch.Tensor
    origin: torch.Tensor


def canonical_frame(joints0: torch.Tensor) -> Frame:
    """Frame from one pose's joints (..., 22, 3): pelvis origin, hips on +x, y up."""
    x = joints0[..., LEFT_HIP, :] - joints0[..., RIGHT_HIP, :]
    x = torch.stack([x[..., 0], torch.zeros_like(x[..., 1]), x[..., 2]], dim=-1)
    x = x / x.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    y = torch.zeros_like(x)
    y[..., 1] = 1.0
    z = torch.cross(x, y, dim=-1)
    return Frame(rot=torch.stack([x, y, z], dim=-1), origin=joints0[..., PELVIS, :])


def points_to_canonical(p: torch.Tensor, frame: Frame) -> torch.Tensor:
    """Points (..., T, J, 3) or (..., J, 3) relative to a frame with leading dims (...)."""
    rt = frame.rot.transpose(-1, -2)
    o = frame.origin
    while rt.dim() < p.dim() + 1:
        rt, o = rt.unsqueeze(-3), o.unsqueeze(-2)
    return ((p - o).unsqueeze(-2) @ rt.transpose(-1, -2)).squeeze(-2)


def points_to_world(p: torch.Tensor, frame: Frame) -> torch.Tensor:
    """Inverse of :func:`points_to_canonical`."""
    r, o = frame.rot, frame.origin
    while r.dim() < p.dim() + 1:
        r, o = r.unsqueeze(-3), o.unsqueeze(-2)
    return (p.unsqueeze(-2) @ r.transpose(-1, -2)).squeeze(-2) + o


def vectors_to_canonical(v: torch.Tensor, frame: Frame) -> torch.Tensor:
    """Free vectors (velocities) (..., *, 3): rotation only."""
    rt = frame.rot.transpose(-1, -2)
    while rt.dim() < v.dim() + 1:
        rt = rt.unsqueeze(-3)
    return (v.unsqueeze(-2) @ rt.transpose(-1, -2)).squeeze(-2)


def vectors_to_world(v: torch.Tensor, frame: Frame) -> torch.Tensor:
    """Inverse of :func:`vectors_to_canonical`."""
    r = frame.rot
    while r.dim() < v.dim() + 1:
        r = r.unsqueeze(-3)
    return (v.unsqueeze(-2) @ r.transpose(-1, -2)).squeeze(-2)


def rotations_to_canonical(root_rot: torch.Tensor, frame: Frame) -> torch.Tensor:
    """Root orientations (..., T, 3, 3): R_c^T R_root."""
    rt = frame.rot.transpose(-1, -2)
    while rt.dim() < root_rot.dim():
        rt = rt.unsqueeze(-3)
    return rt @ root_rot


def rotations_to_world(root_rot: torch.Tensor, frame: Frame) -> torch.Tensor:
    """Inverse of :func:`rotations_to_canonical`."""
    r = frame.rot
    while r.dim() < root_rot.dim():
        r = r.unsqueeze(-3)
    return r @ root_rot


def transl_to_canonical(transl: torch.Tensor, pelvis_rest: torch.Tensor, frame: Frame) -> torch.Tensor:
    """Translation (..., T, 3) with pelvis rest P(beta) (..., 3): R_c^T (transl + P - t_c) - P."""
    p = pelvis_rest.unsqueeze(-2) if transl.dim() > pelvis_rest.dim() else pelvis_rest
    return points_to_canonical(transl + p, frame) - p


def transl_to_world(transl: torch.Tensor, pelvis_rest: torch.Tensor, frame: Frame) -> torch.Tensor:
    """Inverse of :func:`transl_to_canonical`."""
    p = pelvis_rest.unsqueeze(-2) if transl.dim() > pelvis_rest.dim() else pelvis_rest
    return points_to_world(transl + p, frame) - p
