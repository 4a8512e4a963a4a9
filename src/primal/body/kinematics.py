"""Batched, differentiable forward kinematics of the 22-joint chain."""
from __future__ import annotations

import torch

from primal.body.skeleton import PARENTS


def forward_kinematics(rest_joints: torch.Tensor, rotmats: torch.Tensor, transl: torch.Tensor) -> torch.Tensor:
    """World joint positions of a posed skeleton (the SMPL/SMPL-X rigid chain).

    rest_joints: (..., 22, 3) joint locations at zero pose for the body's shape.
    rotmats:     (..., 22, 3, 3) local rotations (root orientation first, then 21 body joints).
    transl:      (..., 3) global translation (added to every joint; the root rotates about the pelvis).
    Leading dims broadcast. Returns (..., 22, 3).
    """
    lead = torch.broadcast_shapes(rest_joints.shape[:-2], rotmats.shape[:-3], transl.shape[:-1])
    rest = rest_joints.expand(*lead, *rest_joints.shape[-2:])
    rot = rotmats.expand(*lead, *rotmats.shape[-3:])
    glob_r = [rot[..., 0, :, :]]
    glob_p = [rest[..., 0, :]]
    for j in range(1, len(PARENTS)):
        p = PARENTS[j]
        bone = (rest[..., j, :] - rest[..., p, :]).unsqueeze(-1)  # (..., 3, 1)
        glob_p.append(glob_p[p] + (glob_r[p] @ bone).squeeze(-1))
        glob_r.append(glob_r[p] @ rot[..., j, :, :])
    return torch.stack(glob_p, dim=-2) + transl.unsqueeze(-2)
