"""Rotation conversions, all batched over leading dims, in torch (through roma).

Glossary and conventions (the only place they are stated):
- ``aa``  axis-angle vector (..., 3), radians, right-handed.
- ``mat`` rotation matrix (..., 3, 3) acting on column vectors: ``p' = R @ p``.
- ``6d``  the first two ROWS of ``mat``, flattened row-major: (r00 r01 r02 r10 r11 r12).
          Decoding applies Gram-Schmidt to those two rows; the third row is their cross product.
- ``quat`` unit quaternion (..., 4) in roma's XYZW order (only used for slerp).
"""
from __future__ import annotations

import roma
import torch


def aa_to_mat(aa: torch.Tensor) -> torch.Tensor:
    """Axis-angle (..., 3) -> rotation matrix (..., 3, 3)."""
    return roma.rotvec_to_rotmat(aa)


def mat_to_aa(mat: torch.Tensor) -> torch.Tensor:
    """Rotation matrix (..., 3, 3) -> axis-angle (..., 3), angle in [0, pi]."""
    return roma.rotmat_to_rotvec(mat)


def mat_to_6d(mat: torch.Tensor) -> torch.Tensor:
    """Rotation matrix (..., 3, 3) -> 6D (..., 6): the first two rows, flattened."""
    return mat[..., :2, :].reshape(*mat.shape[:-2], 6)


def sixd_to_mat(d6: torch.Tensor) -> torch.Tensor:
    """6D (..., 6) -> rotation matrix (..., 3, 3) by Gram-Schmidt on the two rows.

    Rows a = d6[:3], b = d6[3:]: r0 = a / |a|, r1 = (b - (r0.b) r0) / |.|, r2 = r0 x r1 (the same
    maths as ``roma.special_gramschmidt`` on the transpose). Written on the 6 components as whole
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
    q0, q1 = roma.rotvec_to_unitquat(aa0), roma.rotvec_to_unitquat(aa1)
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
    return roma.unitquat_to_rotvec(q / q.norm(dim=-1, keepdim=True))


def yaw_matrix(angle: torch.Tensor) -> torch.Tensor:
    """Rotation about +y (Y-up world) by ``angle`` (...) radians -> (..., 3, 3)."""
    c, s = torch.cos(angle), torch.sin(angle)
    z, o = torch.zeros_like(angle), torch.ones_like(angle)
    return torch.stack([c, z, s, z, o, z, -s, z, c], dim=-1).reshape(*angle.shape, 3, 3)
