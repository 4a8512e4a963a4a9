"""Canonical frame of a window (docs/state.md) and the Z-up -> Y-up conversion of raw AMASS (docs/data.md)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from primal.body.rotations import aa_to_mat, mat_to_aa
from primal.body.skeleton import FEET, HEAD, LEFT_HIP, PELVIS, RIGHT_HIP
from primal.data.coords import ZUP_TO_YUP, rotate_root, yup_to_zup, zup_to_yup
from primal.motion import canonical as cn

D = torch.float64


def random_motion(gen, b=3, t=6, tilt=0.4):
    """World params (betas (b,10), transl (b,t,3), rotmats (b,t,22,3,3)): any yaw, some tilt."""
    betas = torch.randn(b, 10, generator=gen, dtype=D)
    yaw = torch.rand(b, t, 1, generator=gen, dtype=D) * 2 * math.pi
    root = aa_to_mat(torch.cat([torch.zeros_like(yaw), yaw, torch.zeros_like(yaw)], -1))
    root = root @ aa_to_mat(torch.randn(b, t, 3, generator=gen, dtype=D) * tilt)
    pose = aa_to_mat(torch.randn(b, t, 21, 3, generator=gen, dtype=D) * 0.4)
    transl = torch.randn(b, t, 3, generator=gen, dtype=D) * 2.0
    return betas, transl, torch.cat([root[:, :, None], pose], 2)


def fk(body, betas, transl, rotmats):
    return body.joints_from_rotmats(betas[:, None], transl, rotmats)  # (b, t, 22, 3)


def test_frame_is_pelvis_origin_hips_on_x_y_up(body64, gen):
    betas, transl, rot = random_motion(gen, tilt=0.6)
    joints = fk(body64, betas, transl, rot)
    frame = cn.canonical_frame(joints[:, 0])
    r = frame.rot
    torch.testing.assert_close(r.transpose(-1, -2) @ r, torch.eye(3, dtype=D).expand_as(r), atol=1e-12, rtol=0)
    torch.testing.assert_close(torch.linalg.det(r), torch.ones(3, dtype=D), atol=1e-12, rtol=0)
    torch.testing.assert_close(r[:, :, 1], torch.tensor([0.0, 1.0, 0.0], dtype=D).expand(3, 3))  # y column: up
    torch.testing.assert_close(r[:, 1, :], torch.tensor([0.0, 1.0, 0.0], dtype=D).expand(3, 3))  # pure yaw
    torch.testing.assert_close(r[..., 2], torch.cross(r[..., 0], r[..., 1], dim=-1))  # z = x cross y
    jc = cn.points_to_canonical(joints, frame)
    torch.testing.assert_close(jc[:, 0, PELVIS], torch.zeros(3, 3, dtype=D), atol=1e-12, rtol=0)
    hips = jc[:, 0, LEFT_HIP] - jc[:, 0, RIGHT_HIP]
    assert (hips[:, 0] > 0.05).all()
    torch.testing.assert_close(hips[:, 2], torch.zeros(3, dtype=D), atol=1e-12, rtol=0)
    # heights are kept relative to the frame-0 pelvis (no tilt is removed, only yaw)
    torch.testing.assert_close(jc[..., 1], joints[..., 1] - joints[:, :1, :1, 1], atol=1e-12, rtol=0)


def test_frame_of_a_body_facing_forward_is_identity(body64):
    betas = torch.zeros(1, 10, dtype=D)
    rot = torch.eye(3, dtype=D).expand(1, 1, 22, 3, 3)
    j = fk(body64, betas, torch.tensor([[[0.3, 0.1, -2.0]]], dtype=D), rot)
    frame = cn.canonical_frame(j[:, 0])
    # the SMPL-X rest hips are not exactly level in z (about 2 deg of yaw), so only nearly identity
    torch.testing.assert_close(frame.rot[0], torch.eye(3, dtype=D), atol=0.05, rtol=0)
    # a body turned 90 deg left (faces +x) gives a frame whose forward axis z is world +x
    yaw = aa_to_mat(torch.tensor([0.0, math.pi / 2, 0.0], dtype=D))
    rot = rot.clone()
    rot[:, :, 0] = yaw
    frame = cn.canonical_frame(fk(body64, betas, torch.zeros(1, 1, 3, dtype=D), rot)[:, 0])
    torch.testing.assert_close(frame.rot[0, :, 2], torch.tensor([1.0, 0.0, 0.0], dtype=D), atol=0.05, rtol=0)


def test_world_canonical_world_round_trips(body64, gen):
    betas, transl, rot = random_motion(gen)
    joints = fk(body64, betas, transl, rot)
    vels = joints[:, 1:] - joints[:, :-1]
    frame = cn.canonical_frame(joints[:, 0])
    p = body64.pelvis_rest(betas)
    close = dict(atol=1e-12, rtol=0)
    torch.testing.assert_close(cn.transl_to_world(cn.transl_to_canonical(transl, p, frame), p, frame), transl, **close)
    root = rot[:, :, 0]
    torch.testing.assert_close(cn.rotations_to_world(cn.rotations_to_canonical(root, frame), frame), root, **close)
    torch.testing.assert_close(cn.points_to_world(cn.points_to_canonical(joints, frame), frame), joints, **close)
    torch.testing.assert_close(cn.vectors_to_world(cn.vectors_to_canonical(vels, frame), frame), vels, **close)
    # single-frame inputs (no time axis) and a frame without leading dims
    torch.testing.assert_close(cn.transl_to_world(cn.transl_to_canonical(transl[:, 0], p, frame), p, frame),
                               transl[:, 0], **close)
    f0 = cn.Frame(rot=frame.rot[0], origin=frame.origin[0])
    torch.testing.assert_close(cn.points_to_world(cn.points_to_canonical(joints[0], f0), f0), joints[0], **close)
    # velocities are free vectors: rotating them equals differencing the canonical joints
    jc = cn.points_to_canonical(joints, frame)
    torch.testing.assert_close(cn.vectors_to_canonical(vels, frame), jc[:, 1:] - jc[:, :-1], **close)


def test_fk_of_canonical_params_equals_canonical_fk(body64, gen):
    betas, transl, rot = random_motion(gen, b=4, t=5)
    joints = fk(body64, betas, transl, rot)
    frame = cn.canonical_frame(joints[:, 0])
    p = body64.pelvis_rest(betas)
    c_transl = cn.transl_to_canonical(transl, p, frame)
    c_rot = torch.cat([cn.rotations_to_canonical(rot[:, :, 0], frame)[:, :, None], rot[:, :, 1:]], 2)
    torch.testing.assert_close(fk(body64, betas, c_transl, c_rot), cn.points_to_canonical(joints, frame),
                               atol=1e-12, rtol=0)
    # and back: FK of world params recovered from canonical ones equals the original joints
    w_transl = cn.transl_to_world(c_transl, p, frame)
    w_rot = torch.cat([cn.rotations_to_world(c_rot[:, :, 0], frame)[:, :, None], c_rot[:, :, 1:]], 2)
    torch.testing.assert_close(fk(body64, betas, w_transl, w_rot), joints, atol=1e-12, rtol=0)
    # the pelvis term matters: the naive R^T (transl - t_c) is off whenever the frame turns
    naive = cn.points_to_canonical(transl, frame) + 0 * p[:, None]
    assert (fk(body64, betas, naive, c_rot) - cn.points_to_canonical(joints, frame)).abs().max() > 1e-3


# --- Z-up (raw AMASS) -> Y-up -------------------------------------------------------------------
def _np_fk(body64, betas, root_aa, pose_aa, transl):
    t = lambda a: torch.as_tensor(np.asarray(a), dtype=D)  # noqa: E731
    return body64.joints(t(betas), t(transl), t(root_aa), t(pose_aa)).numpy()


def test_zup_matrix_is_the_point_map():
    x, y, z = np.random.default_rng(0).normal(size=3)
    np.testing.assert_allclose(ZUP_TO_YUP @ np.array([x, y, z]), [x, z, -y])
    np.testing.assert_allclose(np.linalg.det(ZUP_TO_YUP), 1.0)


def test_zup_to_yup_round_trip(body64):
    rng = np.random.default_rng(1)
    root = rng.normal(size=(20, 3))
    transl = rng.normal(size=(20, 3))
    p = body64.pelvis_rest(torch.as_tensor(rng.normal(size=10), dtype=D)).numpy()
    r2, t2 = yup_to_zup(*zup_to_yup(root, transl, p), p)
    np.testing.assert_allclose(aa_to_mat(torch.as_tensor(r2)).numpy(), aa_to_mat(torch.as_tensor(root)).numpy(),
                               atol=1e-12)
    np.testing.assert_allclose(t2, transl, atol=1e-12)


def test_upright_zup_body_becomes_upright_yup(body64):
    rng = np.random.default_rng(2)
    t = 8
    betas = rng.normal(size=(t, 10))
    # standing in Z-up: SMPL-X's body up axis (+y) turned onto +z (Rx +90 deg), then any heading about z
    heading = rng.uniform(0, 2 * np.pi, t)
    r = aa_to_mat(torch.as_tensor(np.stack([0 * heading, 0 * heading, heading], -1))) @ aa_to_mat(
        torch.tensor([math.pi / 2, 0.0, 0.0], dtype=D))
    root = mat_to_aa(r).numpy()
    pose = np.zeros((t, 63))
    transl = rng.normal(size=(t, 3))
    jz = _np_fk(body64, betas, root, pose, transl)
    assert (jz[:, PELVIS, 2] > jz[:, FEET, 2].max(-1) + 0.5).all()  # precondition: up is +z
    p = body64.pelvis_rest(torch.as_tensor(betas)).numpy()
    root_y, transl_y = zup_to_yup(root, transl, p)
    jy = _np_fk(body64, betas, root_y, pose, transl_y)
    assert (jy[:, PELVIS, 1] > jy[:, FEET, 1].max(-1) + 0.5).all()
    assert (jy[:, HEAD, 1] > jy[:, PELVIS, 1] + 0.3).all()
    np.testing.assert_allclose(jy[:, HEAD, [0, 2]], jy[:, PELVIS, [0, 2]], atol=0.1)


def test_converted_params_fk_equals_mapped_joints(body64):
    rng = np.random.default_rng(3)
    t = 10
    betas = rng.normal(size=(t, 10))
    root, pose, transl = rng.normal(size=(t, 3)), rng.normal(size=(t, 63)) * 0.4, rng.normal(size=(t, 3))
    p = body64.pelvis_rest(torch.as_tensor(betas)).numpy()
    jz = _np_fk(body64, betas, root, pose, transl)
    root_y, transl_y = zup_to_yup(root, transl, p)
    np.testing.assert_allclose(_np_fk(body64, betas, root_y, pose, transl_y), jz @ ZUP_TO_YUP.T, atol=1e-12)
    # any global rotation, same law (rotate_root is the shared primitive)
    g = aa_to_mat(torch.tensor([0.3, -1.2, 2.0], dtype=D)).numpy()
    root_g, transl_g = rotate_root(root, transl, p, g)
    np.testing.assert_allclose(_np_fk(body64, betas, root_g, pose, transl_g), jz @ g.T, atol=1e-12)


def test_real_amass_clip_is_upright_after_conversion(body64, mocap_dir):
    path = mocap_dir / "amass-smplh" / "human_body_prior_amass_sample.npz"
    if not path.exists():
        pytest.skip(f"{path.name} not in {mocap_dir}")
    with np.load(path) as data:
        poses, transl = np.asarray(data["poses"], np.float64)[::10], np.asarray(data["trans"], np.float64)[::10]
    betas = np.zeros((len(poses), 10))  # SMPL-H betas are not SMPL-X betas (see the fixtures README)
    p = body64.pelvis_rest(torch.as_tensor(betas)).numpy()
    root_y, transl_y = zup_to_yup(poses[:, :3], transl, p)
    jy = _np_fk(body64, betas, root_y, poses[:, 3:66], transl_y)
    assert (jy[:, HEAD, 1] > jy[:, PELVIS, 1] + 0.3).all()
    assert (jy[:, PELVIS, 1] > jy[:, FEET, 1].min(-1) + 0.5).all()
    # the lowest foot is near the floor (y = 0) for a walking clip
    assert abs(np.median(jy[:, FEET, 1].min(-1))) < 0.15
