"""Training windows (docs/state.md): W loaded frames -> W-1 canonical 267-d states."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from primal.body.rotations import aa_to_mat, sixd_to_mat
from primal.body.skeleton import LEFT_HIP, RIGHT_HIP
from primal.data.coords import zup_to_yup
from primal.motion import canonical as cn
from primal.motion.layout import FPS, LAYOUT, StateLayout
from primal.motion.states import make_windows

D = torch.float64


def world_windows(gen, b=3, w=16, dtype=D):
    """A smooth random motion per batch item: walking-ish translation, turning root, swinging limbs."""
    t = torch.arange(w, dtype=D)[None, :, None]
    betas = torch.randn(b, 10, generator=gen, dtype=D)
    yaw0 = torch.rand(b, 1, 1, generator=gen, dtype=D) * 2 * math.pi
    yaw = yaw0 + 0.05 * t
    root = aa_to_mat(torch.cat([torch.zeros_like(yaw), yaw, torch.zeros_like(yaw)], -1)) @ aa_to_mat(
        torch.randn(b, 1, 3, generator=gen, dtype=D) * 0.2)
    amp = torch.randn(b, 1, 21, 3, generator=gen, dtype=D) * 0.3
    pose = aa_to_mat(amp * torch.sin(0.3 * t[..., None] + torch.randn(b, 1, 21, 1, generator=gen, dtype=D)))
    transl = torch.randn(b, 1, 3, generator=gen, dtype=D) * 3 + 0.04 * t * torch.randn(b, 1, 3, generator=gen, dtype=D)
    rot = torch.cat([root[:, :, None], pose], 2)
    return betas.to(dtype), transl.to(dtype), rot.to(dtype)


def decode(x):
    """State (..., 267) -> transl (..., 3), local rotmats (..., 22, 3, 3)."""
    return LAYOUT.get_transl(x), sixd_to_mat(LAYOUT.get_rot6d(x))


def test_layout_slices():
    assert LAYOUT.dim == 267 and FPS == 30
    assert (LAYOUT.transl, LAYOUT.root6d, LAYOUT.pose6d) == (slice(0, 3), slice(3, 9), slice(9, 135))
    assert (LAYOUT.joints, LAYOUT.vels, LAYOUT.params) == (slice(135, 201), slice(201, 267), slice(0, 135))
    assert LAYOUT.rot6d == slice(3, 135)
    x = torch.arange(2 * 267.0).reshape(2, 267)
    assert LAYOUT.get_joints(x)[1, 1, 0] == 267 + 135 + 3  # joint-major: j0x j0y j0z j1x ...
    packed = LAYOUT.pack(LAYOUT.get_transl(x), LAYOUT.get_rot6d(x), LAYOUT.get_joints(x), LAYOUT.get_vels(x))
    torch.testing.assert_close(packed, x)
    y = LAYOUT.replace(x, "vels", torch.zeros(2, 22, 3))
    assert (y[:, 201:] == 0).all() and (y[:, :201] == x[:, :201]).all() and (x[:, 201:] != 0).any()
    assert StateLayout(num_joints=5).dim == 3 + 6 * 5 + 3 * 5 * 2


@pytest.mark.parametrize("w", [16, 9])
def test_window_shapes(body, gen, w):
    betas, transl, rot = world_windows(gen, b=4, w=w, dtype=torch.float32)
    x = make_windows(body, betas, transl, rot)
    assert x.shape == (4, w - 1, 267)
    assert x.dtype == torch.float32 and torch.isfinite(x).all()


def test_window_channels_are_consistent(body64, gen):
    betas, transl, rot = world_windows(gen)
    x = make_windows(body64, betas, transl, rot)
    c_transl, c_rot = decode(x)
    joints, vels = LAYOUT.get_joints(x), LAYOUT.get_vels(x)
    close = dict(atol=1e-10, rtol=0)
    # joint channel = FK of the canonical params in the same state
    torch.testing.assert_close(body64.joints_from_rotmats(betas[:, None], c_transl, c_rot), joints, **close)
    # velocity i = J[i+1] - J[i] (m/frame); the last one uses the 16th frame, which has no state
    torch.testing.assert_close(vels[:, :-1], joints[:, 1:] - joints[:, :-1], **close)
    # frame 0: pelvis at the origin, hips along +x
    torch.testing.assert_close(joints[:, 0, 0], torch.zeros(3, 3, dtype=D), **close)
    hips = joints[:, 0, LEFT_HIP] - joints[:, 0, RIGHT_HIP]
    assert (hips[:, 0] > 0).all()
    torch.testing.assert_close(hips[:, 2], torch.zeros(3, dtype=D), **close)
    # body pose is untouched (only the root is re-expressed)
    torch.testing.assert_close(c_rot[:, :, 1:], rot[:, :-1, 1:], **close)


def test_window_matches_world_fk(body64, gen):
    betas, transl, rot = world_windows(gen)
    x = make_windows(body64, betas, transl, rot)
    world = body64.joints_from_rotmats(betas[:, None], transl, rot)  # (B, 16, 22, 3)
    frame = cn.canonical_frame(world[:, 0])
    expect = cn.points_to_canonical(world, frame)
    close = dict(atol=1e-10, rtol=0)
    torch.testing.assert_close(LAYOUT.get_joints(x), expect[:, :-1], **close)
    torch.testing.assert_close(LAYOUT.get_vels(x), expect[:, 1:] - expect[:, :-1], **close)
    # params map back to the world ones
    c_transl, c_rot = decode(x)
    p = body64.pelvis_rest(betas)
    torch.testing.assert_close(cn.transl_to_world(c_transl, p, frame), transl[:, :-1], **close)
    torch.testing.assert_close(cn.rotations_to_world(c_rot[:, :, 0], frame), rot[:, :-1, 0], **close)


def test_window_velocity_scale_and_invariance(body64, gen):
    betas, transl, rot = world_windows(gen, w=9)
    x = make_windows(body64, betas, transl, rot)
    xs = make_windows(body64, betas, transl, rot, vel_scale=FPS)
    torch.testing.assert_close(LAYOUT.get_vels(xs), FPS * LAYOUT.get_vels(x), atol=1e-10, rtol=0)
    torch.testing.assert_close(xs[..., :LAYOUT.vels.start], x[..., :LAYOUT.vels.start], atol=0, rtol=0)
    # a window is invariant to where the motion happens and which way it faces (yaw + shift)
    g = aa_to_mat(torch.tensor([0.0, 1.1, 0.0], dtype=D))
    p = body64.pelvis_rest(betas)[:, None]
    moved_transl = ((g @ (transl + p)[..., None])[..., 0] - p) + torch.tensor([5.0, 0.0, -3.0], dtype=D)
    moved_rot = rot.clone()
    moved_rot[:, :, 0] = g @ rot[:, :, 0]
    torch.testing.assert_close(make_windows(body64, betas, moved_transl, moved_rot), x, atol=1e-10, rtol=0)


def test_windows_from_real_amass_clip(body, mocap_dir):
    path = mocap_dir / "amass-smplh" / "human_body_prior_amass_sample.npz"
    if not path.exists():
        pytest.skip(f"{path.name} not in {mocap_dir}")
    with np.load(path) as data:
        poses = np.asarray(data["poses"], np.float64)[:: 4][:64]  # 120 fps -> 30 fps
        trans = np.asarray(data["trans"], np.float64)[:: 4][:64]
    betas = torch.zeros(1, 10)
    p = body.pelvis_rest(betas)[0].double().numpy()
    root, transl = zup_to_yup(poses[:, :3], trans, p)
    aa = torch.as_tensor(np.concatenate([root[:, None], poses[:, 3:66].reshape(-1, 21, 3)], 1), dtype=torch.float32)
    rot = aa_to_mat(aa).unfold(0, 16, 16).permute(0, 4, 1, 2, 3)  # 4 windows (4, 16, 22, 3, 3)
    tr = torch.as_tensor(transl, dtype=torch.float32).unfold(0, 16, 16).permute(0, 2, 1)
    x = make_windows(body, betas.expand(4, 10), tr, rot)
    assert x.shape == (4, 15, 267)
    joints, vels = LAYOUT.get_joints(x), LAYOUT.get_vels(x)
    torch.testing.assert_close(joints[:, 0, 0], torch.zeros(4, 3), atol=1e-5, rtol=0)
    # walking at about 1 m/s: the pelvis speed is plausible in m/frame, and the body is upright
    speed = vels[:, :, 0].norm(dim=-1).mean() * FPS
    assert 0.3 < speed < 2.5
    assert (joints[:, :, 15, 1] > joints[:, :, 0, 1] + 0.3).all()
