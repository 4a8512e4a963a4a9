"""Training windows: W loaded frames -> W-1 canonical states (docs/state.md)."""
from __future__ import annotations

import torch

from primal.body.models import BodyModel
from primal.body.rotations import mat_to_6d
from primal.motion import canonical as cn
from primal.motion.layout import LAYOUT, StateLayout


def make_windows(body: BodyModel, betas: torch.Tensor, transl: torch.Tensor, rotmats: torch.Tensor,
                 layout: StateLayout = LAYOUT, vel_scale: float = 1.0) -> torch.Tensor:
    """Canonical states from world-frame parameter windows.

    betas (B, K); transl (B, W, 3); rotmats (B, W, 22, 3, 3) local rotations (root first).
    The frame is set by frame 0's FK joints; joints are FK of the canonical params (never taken
    from files); velocity i is J[i+1] - J[i] times ``vel_scale`` (1 = m/frame, 30 = m/s).
    Returns (B, W-1, layout.dim).
    """
    rest = body.rest_joints(betas)  # (B, 22, 3)
    pelvis = rest[..., 0, :]
    world_j0 = body.joints_from_rotmats(betas, transl[:, 0], rotmats[:, 0])  # (B, 22, 3)
    frame = cn.canonical_frame(world_j0)
    c_transl = cn.transl_to_canonical(transl, pelvis, frame)  # (B, W, 3)
    c_root = cn.rotations_to_canonical(rotmats[:, :, 0], frame)  # (B, W, 3, 3)
    c_rot = torch.cat([c_root.unsqueeze(2), rotmats[:, :, 1:]], dim=2)  # (B, W, 22, 3, 3)
    joints = body.joints_from_rotmats(betas.unsqueeze(1), c_transl, c_rot)  # (B, W, 22, 3)
    vels = (joints[:, 1:] - joints[:, :-1]) * vel_scale
    return layout.pack(c_transl[:, :-1], mat_to_6d(c_rot[:, :-1]), joints[:, :-1], vels)
