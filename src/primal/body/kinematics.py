"""Batched, differentiable forward kinematics of the 22-joint chain."""
from __future__ import annotations

import math

import torch

from primal.body.skeleton import PARENTS

_PARENT_OR_SELF = [max(p, 0) for p in PARENTS]  # the root's "parent" is itself (zero bone)


def forward_kinematics(rest_joints: torch.Tensor, rotmats: torch.Tensor, transl: torch.Tensor) -> torch.Tensor:
    """World joint positions of a posed skeleton (the SMPL/SMPL-X rigid chain).

    rest_joints: (..., 22, 3) joint locations at zero pose for the body's shape.
    rotmats:     (..., 22, 3, 3) local rotations (root orientation first, then 21 body joints).
    transl:      (..., 3) global translation (added to every joint; the root rotates about the pelvis).
    Leading dims broadcast. Returns (..., 22, 3).

    G_j = G_parent R_j and p_j = p_parent + G_parent (rest_j - rest_parent), joint by joint.
    The batch is flattened and moved LAST (``(22, 3, 3, M)``), so each 3x3 product is two
    vectorised kernels over all M poses (multiply, sum) instead of a batched matmul of tiny
    matrices: about 2x faster on CPU, the same result up to float rounding.
    """
    lead = torch.broadcast_shapes(rest_joints.shape[:-2], rotmats.shape[:-3], transl.shape[:-1])
    n, m = len(PARENTS), math.prod(lead)
    rot = rotmats.expand(*lead, n, 3, 3).reshape(m, n, 3, 3).permute(1, 2, 3, 0).contiguous()  # (22, 3, 3, M)
    rest = rest_joints.expand(*lead, n, 3).reshape(m, n, 3).permute(1, 2, 0).contiguous()      # (22, 3, M)
    bone = (rest - rest[_PARENT_OR_SELF]).unbind(0)                                              # 22 x (3, M)
    rot = rot.unbind(0)  # 22 x (3, 3, M); unbind, not indexing: its backward is one stack, not 22 zero fills
    glob_r = [rot[0]]   # (3, 3, M) global rotation of each joint
    glob_p = [rest[0]]  # (3, M) position of each joint (before the translation)
    for j in range(1, n):
        p = PARENTS[j]
        g = glob_r[p]
        glob_p.append(glob_p[p] + (g * bone[j].unsqueeze(0)).sum(1))          # G_p @ bone_j
        glob_r.append((g.unsqueeze(2) * rot[j].unsqueeze(0)).sum(1))          # G_p @ R_j
    joints = torch.stack(glob_p, 0).permute(2, 0, 1).reshape(*lead, n, 3)    # (..., 22, 3)
    return joints + transl.unsqueeze(-2)
