"""Rotation conversions, all batched over leading dims, in torch.

Glossary and conventions (the only place they are stated):
- ``aa``  axis-angle vector (..., 3), radians, right-handed.
- ``mat`` rotation matrix (..., 3, 3) acting on column vectors: ``p' = R @ p``.
- ``6d``  the first two ROWS of ``mat``, flattened row-major: (r00 r01 r02 r10 r11 r12).
          Decoding applies Gram-Schmidt to those two rows; the third row is their cross product.
- ``quat`` unit quaternion (..., 4) in XYZW order (scalar last).

Written here rather than taken from a library: the one that did this (roma) imports torch's
compiler stack, about 2 s of every process start, i.e. of every DVC stage (DESIGN.md).
"""
from __future__ import annotations

import torch

SMALL_ANGLE = 1e-4  # below this (rad), the series of sin(x)/x replaces the quotient


def aa_to_quat(aa: torch.Tensor) -> torch.Tensor:
    """Axis-angle (..., 3) -> unit quaternion (..., 4), XYZW (w >= 0 for angles up to pi)."""
    angle = (aa * aa).sum(-1, keepdim=True).clamp_min(1e-30).sqrt()
    small = angle < SMALL_ANGLE
    safe = torch.where(small, torch.ones_like(angle), angle)
    k = torch.where(small, 0.5 - angle * angle / 48.0, torch.sin(0.5 * angle) / safe)  # sin(a/2) / a
    return torch.cat([aa * k, torch.cos(0.5 * angle)], -1)


def quat_to_aa(q: torch.Tensor) -> torch.Tensor:
    """Unit quaternion (..., 4), XYZW -> axis-angle (..., 3), angle in [0, pi]."""
    q = torch.where(q[..., 3:] < 0, -q, q)
    v, w = q[..., :3], q[..., 3:]
    s = (v * v).sum(-1, keepdim=True).clamp_min(1e-30).sqrt()
    small = s < SMALL_ANGLE
    angle = 2.0 * torch.atan2(s, w)
    safe_s = torch.where(small, torch.ones_like(s), s)
    safe_w = torch.where(small, w, torch.ones_like(w))
    k = torch.where(small, 2.0 / safe_w * (1.0 - s * s / (3.0 * safe_w * safe_w)), angle / safe_s)  # angle / s
    return v * k


def quat_to_mat(q: torch.Tensor) -> torch.Tensor:
    """Unit quaternion (..., 4), XYZW -> rotation matrix (..., 3, 3)."""
    x, y, z, w = q.unbind(-1)
    m = torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                     2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                     2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)
    return m.reshape(*q.shape[:-1], 3, 3)


def mat_to_quat(mat: torch.Tensor) -> torch.Tensor:
    """Rotation matrix (..., 3, 3) -> unit quaternion (..., 4), XYZW, w >= 0. Of the four ways to
    read it off the matrix, each row takes the one whose pivot (4 x, 4 y, 4 z or 4 w squared) is
    largest, so no division is by a small number."""
    m = mat.reshape(*mat.shape[:-2], 9)
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m.unbind(-1)
    candidates = torch.stack([
        torch.stack([1 + m00 - m11 - m22, m01 + m10, m02 + m20, m21 - m12], -1),   # pivot x
        torch.stack([m01 + m10, 1 - m00 + m11 - m22, m12 + m21, m02 - m20], -1),   # pivot y
        torch.stack([m02 + m20, m12 + m21, 1 - m00 - m11 + m22, m10 - m01], -1),   # pivot z
        torch.stack([m21 - m12, m02 - m20, m10 - m01, 1 + m00 + m11 + m22], -1),   # pivot w
    ], -2)                                                                         # (..., 4, 4)
    pivots = torch.stack([m00 - m11 - m22, m11 - m00 - m22, m22 - m00 - m11, m00 + m11 + m22], -1)
    best = pivots.argmax(-1, keepdim=True)[..., None].expand(*pivots.shape[:-1], 1, 4)
    q = candidates.gather(-2, best).squeeze(-2)
    q = q / q.norm(dim=-1, keepdim=True)
    return torch.where(q[..., 3:] < 0, -q, q)


def aa_to_mat(aa: torch.Tensor) -> torch.Tensor:
    """Axis-angle (..., 3) -> rotation matrix (..., 3, 3)."""
    return quat_to_mat(aa_to_quat(aa))


def mat_to_aa(mat: torch.Tensor) -> torch.Tensor:
    """Rotation matrix (..., 3, 3) -> axis-angle (..., 3), angle in [0, pi]."""
    return quat_to_aa(mat_to_quat(mat))


def mat_to_6d(mat: torch.Tensor) -> torch.Tensor:
    """Rotation matrix (..., 3, 3) -> 6D (..., 6): the first two rows, flattened."""
    return mat[..., :2, :].reshape(*mat.shape[:-2], 6)


def sixd_to_mat(d6: torch.Tensor) -> torch.Tensor:
    """6D (..., 6) -> rotation matrix (..., 3, 3) by Gram-Schmidt on the two rows.

    Rows a = d6[:3], b = d6[3:]: r0 = a / |a|, r1 = (b - (r0.b) r0) / |.|, r2 = r0 x r1. Written on the 6 components as whole
    tensors because reductions over a size-3 axis are slow on CPU: ~4x faster forward and backward
    for the training losses' 15 x 22 rotations per sample.
    """
    a0, a1, a2, b0, b1, b2 = d6.unbind(-1)
    na = (a0 * a0 + a1 * a1 + a2 * a2).sqrt()
    x0, x1, x2 = a0 / na, a1 / na, a2 / na
    d = x0 * b0 + x1 * b1 + x2 * b2
    y0, y1, y2 = b0 - d * x0, b1 - d * x1, b2 - d * x2
    ny = (y0 * y0 + y1 * y1 + y2 * y2).sqrt()
    y0, y1, y2 = y0 / ny, y1 / ny, y2 / ny
    z0, z1, z2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
    # stack on a new FIRST axis (contiguous writes), then move it last: faster than stacking at -1
    m = torch.stack([x0, x1, x2, y0, y1, y2, z0, z1, z2], 0).movedim(0, -1)
    return m.reshape(*d6.shape[:-1], 3, 3)


def aa_to_6d(aa: torch.Tensor) -> torch.Tensor:
    """Axis-angle (..., 3) -> 6D (..., 6)."""
    return mat_to_6d(aa_to_mat(aa))


def sixd_to_aa(d6: torch.Tensor) -> torch.Tensor:
    """6D (..., 6) -> axis-angle (..., 3)."""
    return mat_to_aa(sixd_to_mat(d6))


def slerp_aa(aa0: torch.Tensor, aa1: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Spherical interpolation between axis-angle rotations; ``w`` (...) in [0, 1] broadcasts."""
    q0, q1 = aa_to_quat(aa0), aa_to_quat(aa1)
    # take the short way round
    q1 = torch.where((q0 * q1).sum(-1, keepdim=True) < 0, -q1, q1)
    dot = (q0 * q1).sum(-1, keepdim=True).clamp(-1.0, 1.0)
    theta = torch.acos(dot)
    w = w.unsqueeze(-1).to(q0.dtype)
    sin_t = torch.sin(theta)
    small = sin_t < 1e-6
    safe = torch.where(small, torch.ones_like(sin_t), sin_t)
    a = torch.where(small, 1.0 - w, torch.sin((1.0 - w) * theta) / safe)
    b = torch.where(small, w, torch.sin(w * theta) / safe)
    q = a * q0 + b * q1
    return quat_to_aa(q / q.norm(dim=-1, keepdim=True))


def yaw_matrix(angle: torch.Tensor) -> torch.Tensor:
    """Rotation about +y (Y-up world) by ``angle`` (...) radians -> (..., 3, 3)."""
    c, s = torch.cos(angle), torch.sin(angle)
    z, o = torch.zeros_like(angle), torch.ones_like(angle)
    return torch.stack([c, z, s, z, o, z, -s, z, c], dim=-1).reshape(*angle.shape, 3, 3)
