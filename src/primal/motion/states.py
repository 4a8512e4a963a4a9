"""Canonical states (docs/state.md): the one place that builds, re-frames, poses and un-frames them.

A state packs translation, 6D rotations, joints and joint velocities (``StateLayout``) in the
canonical frame of a window (:mod:`primal.motion.canonical`). Training windows, the baselines'
re-framed windows, the rollout's history and its way back to the world all go through here.
"""
from __future__ import annotations

import torch

from primal.body.models import BodyModel
from primal.body.rotations import mat_to_6d, sixd_to_mat
from primal.motion import canonical as cn
from primal.motion.layout import LAYOUT, StateLayout


def joints_of_params(body: BodyModel, betas: torch.Tensor, transl: torch.Tensor,
                     rotmats: torch.Tensor) -> torch.Tensor:
    """FK joints (B, ..., 22, 3) of transl (B, ..., 3) and rotations (B, ..., 22, 3, 3); betas (B, K)."""
    b = betas.reshape(betas.shape[0], *([1] * (transl.dim() - 2)), betas.shape[-1])
    return body.joints_from_rotmats(b, transl, rotmats)


def joints_of_states(states: torch.Tensor, body: BodyModel, betas: torch.Tensor,
                     layout: StateLayout = LAYOUT) -> torch.Tensor:
    """FK joints (B, ..., 22, 3) of the parameters in ``states`` (B, ..., D); betas (B, K)."""
    return joints_of_params(body, betas, layout.get_transl(states), sixd_to_mat(layout.get_rot6d(states)))


def params_to_frame(transl: torch.Tensor, rotmats: torch.Tensor, pelvis: torch.Tensor,
                    frame: cn.Frame) -> tuple[torch.Tensor, torch.Tensor]:
    """World params (B, T, 3), (B, T, 22, 3, 3) (root in the world, body local) -> the same in ``frame``;
    pelvis: the rest pelvis P(beta) (B, 3) the root rotates about."""
    c_transl = cn.transl_to_canonical(transl, pelvis, frame)
    c_root = cn.rotations_to_canonical(rotmats[:, :, 0], frame)
    return c_transl, torch.cat([c_root[:, :, None], rotmats[:, :, 1:]], dim=2)


def world_to_states(transl: torch.Tensor, rotmats: torch.Tensor, joints: torch.Tensor, vels: torch.Tensor,
                    pelvis: torch.Tensor, frame: cn.Frame, layout: StateLayout = LAYOUT) -> torch.Tensor:
    """World params, joints (B, T, 22, 3) and velocities (B, T, 22, 3) -> states (B, T, D) in ``frame``."""
    c_transl, c_rot = params_to_frame(transl, rotmats, pelvis, frame)
    return layout.pack(c_transl, mat_to_6d(c_rot), cn.points_to_canonical(joints, frame),
                       cn.vectors_to_canonical(vels, frame))


def states_to_world(states: torch.Tensor, pelvis: torch.Tensor, frame: cn.Frame,
                    layout: StateLayout = LAYOUT) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """States (B, T, D) in ``frame`` -> world transl (B, T, 3), rotations (B, T, 22, 3, 3) and the
    joint channel (B, T, 22, 3) in the world."""
    transl = cn.transl_to_world(layout.get_transl(states), pelvis, frame)
    rot = sixd_to_mat(layout.get_rot6d(states))
    rot = torch.cat([cn.rotations_to_world(rot[:, :, :1], frame), rot[:, :, 1:]], dim=2)
    return transl, rot, cn.points_to_world(layout.get_joints(states), frame)


def make_windows(body: BodyModel, betas: torch.Tensor, transl: torch.Tensor, rotmats: torch.Tensor,
                 layout: StateLayout = LAYOUT, vel_scale: float = 1.0) -> torch.Tensor:
    """Training windows: W world frames -> W-1 canonical states (B, W-1, D).

    betas (B, K); transl (B, W, 3); rotmats (B, W, 22, 3, 3) local rotations (root first).
    The frame is set by frame 0's FK joints; joints are FK of the canonical params (never taken
    from files); velocity i is J[i+1] - J[i] times ``vel_scale`` (1 = m/frame, 30 = m/s).
    """
    pelvis = body.pelvis_rest(betas)
    frame = cn.canonical_frame(joints_of_params(body, betas, transl[:, 0], rotmats[:, 0]))
    c_transl, c_rot = params_to_frame(transl, rotmats, pelvis, frame)
    joints = joints_of_params(body, betas, c_transl, c_rot)  # (B, W, 22, 3)
    vels = (joints[:, 1:] - joints[:, :-1]) * vel_scale
    return layout.pack(c_transl[:, :-1], mat_to_6d(c_rot[:, :-1]), joints[:, :-1], vels)


def reframe_states(states: torch.Tensor, betas: torch.Tensor, body: BodyModel, index: int,
                   layout: StateLayout = LAYOUT) -> torch.Tensor:
    """States (B, W, D) of a canonical window -> the same states in the canonical frame of state ``index``.

    The frame of state ``index`` comes from its joint channel, as the data pipeline and the rollout
    build frames, so the result is the window canonicalized at that state. Rigid maps only:
    translation (pelvis-aware), root orientation, joints and velocities change; body rotations do not.
    """
    if index == 0:
        return states
    frame = cn.canonical_frame(layout.get_joints(states[:, index]))
    transl = cn.transl_to_canonical(layout.get_transl(states), body.pelvis_rest(betas), frame)
    rot6d = layout.get_rot6d(states)  # (B, W, 22, 6)
    root = mat_to_6d(cn.rotations_to_canonical(sixd_to_mat(rot6d[:, :, 0]), frame))  # (B, W, 6)
    rot6d = torch.cat([root[:, :, None], rot6d[:, :, 1:]], dim=2)
    joints = cn.points_to_canonical(layout.get_joints(states), frame)
    vels = cn.vectors_to_canonical(layout.get_vels(states), frame)
    return layout.pack(transl, rot6d, joints, vels)
