"""Rotation conventions: axis-angle, matrices, 6D = first two ROWS (Gram-Schmidt decode), slerp, yaw."""
from __future__ import annotations

import math

import pytest
import torch

from primal.body.rotations import (aa_to_6d, aa_to_mat, mat_to_6d, mat_to_aa, sixd_to_aa, sixd_to_mat,
                                   slerp_aa, yaw_matrix)

D = torch.float64


def random_aa(gen: torch.Generator, *shape: int, max_angle: float = math.pi - 1e-3) -> torch.Tensor:
    """Axis-angle with uniformly random axis and angle in [0, max_angle)."""
    axis = torch.randn(*shape, 3, generator=gen, dtype=D)
    axis = axis / axis.norm(dim=-1, keepdim=True)
    return axis * torch.rand(*shape, 1, generator=gen, dtype=D) * max_angle


def assert_rotation(r: torch.Tensor, atol: float = 1e-10) -> None:
    eye = torch.eye(3, dtype=r.dtype).expand_as(r)
    torch.testing.assert_close(r @ r.transpose(-1, -2), eye, atol=atol, rtol=0)
    torch.testing.assert_close(torch.linalg.det(r), torch.ones(r.shape[:-2], dtype=r.dtype), atol=atol, rtol=0)


def test_aa_mat_aa_round_trip(gen):
    aa = random_aa(gen, 4, 7)
    r = aa_to_mat(aa)
    assert r.shape == (4, 7, 3, 3)
    assert_rotation(r)
    torch.testing.assert_close(mat_to_aa(r), aa, atol=1e-9, rtol=0)


def test_aa_to_mat_is_right_handed_column_convention():
    # +90 deg about +z maps the column vector +x to +y (p' = R @ p)
    r = aa_to_mat(torch.tensor([0.0, 0.0, math.pi / 2], dtype=D))
    torch.testing.assert_close(r @ torch.tensor([1.0, 0.0, 0.0], dtype=D), torch.tensor([0.0, 1.0, 0.0], dtype=D))


def test_6d_is_first_two_rows_flattened(gen):
    r = aa_to_mat(random_aa(gen, 5))
    d6 = mat_to_6d(r)
    assert d6.shape == (5, 6)
    torch.testing.assert_close(d6[:, :3], r[:, 0, :], atol=0, rtol=0)
    torch.testing.assert_close(d6[:, 3:], r[:, 1, :], atol=0, rtol=0)
    torch.testing.assert_close(aa_to_6d(random_aa(torch.Generator().manual_seed(0), 5)),
                               mat_to_6d(aa_to_mat(random_aa(torch.Generator().manual_seed(0), 5))))


def test_mat_6d_mat_round_trip(gen):
    r = aa_to_mat(random_aa(gen, 3, 22))
    torch.testing.assert_close(sixd_to_mat(mat_to_6d(r)), r, atol=1e-12, rtol=0)
    aa = random_aa(gen, 10)
    torch.testing.assert_close(sixd_to_aa(aa_to_6d(aa)), aa, atol=1e-9, rtol=0)


def test_6d_decode_of_perturbed_input_is_gram_schmidt(gen):
    r = aa_to_mat(random_aa(gen, 50))
    noisy = r + 0.2 * torch.randn(r.shape, generator=gen, dtype=D)
    d6 = mat_to_6d(noisy) * 3.0  # decoding is invariant to scaling the rows
    out = sixd_to_mat(d6)
    assert_rotation(out)
    a, b = noisy[:, 0], noisy[:, 1]
    e0 = a / a.norm(dim=-1, keepdim=True)
    b_perp = b - (b * e0).sum(-1, keepdim=True) * e0
    e1 = b_perp / b_perp.norm(dim=-1, keepdim=True)
    expect = torch.stack([e0, e1, torch.cross(e0, e1, dim=-1)], dim=-2)
    torch.testing.assert_close(out, expect, atol=1e-12, rtol=0)
    # the first row keeps its direction; the second stays in the plane of the two input rows
    torch.testing.assert_close(torch.cross(out[:, 0], a, dim=-1), torch.zeros_like(a), atol=1e-12, rtol=0)
    assert ((out[:, 0] * a).sum(-1) > 0).all()
    torch.testing.assert_close((out[:, 2] * b).sum(-1), torch.zeros(50, dtype=D), atol=1e-12, rtol=0)
    assert ((out[:, 1] * b).sum(-1) > 0).all()


def test_6d_decode_is_differentiable(gen):
    d6 = mat_to_6d(aa_to_mat(random_aa(gen, 2)) + 0.1).requires_grad_(True)
    assert torch.autograd.gradcheck(sixd_to_mat, (d6,))


def _angle_between(aa0: torch.Tensor, aa1: torch.Tensor) -> torch.Tensor:
    rel = aa_to_mat(aa0).transpose(-1, -2) @ aa_to_mat(aa1)
    return mat_to_aa(rel).norm(dim=-1)


def test_slerp_endpoints_and_midpoint(gen):
    aa0, aa1 = random_aa(gen, 20), random_aa(gen, 20)
    r0, r1 = aa_to_mat(aa0), aa_to_mat(aa1)
    zeros, ones = torch.zeros(20, dtype=D), torch.ones(20, dtype=D)
    torch.testing.assert_close(aa_to_mat(slerp_aa(aa0, aa1, zeros)), r0, atol=1e-9, rtol=0)
    torch.testing.assert_close(aa_to_mat(slerp_aa(aa0, aa1, ones)), r1, atol=1e-9, rtol=0)
    mid = slerp_aa(aa0, aa1, 0.5 * ones)
    # midpoint = r0 exp(log(r0^T r1) / 2): half the geodesic from r0, and the same distance to r1
    half = aa_to_mat(mat_to_aa(r0.transpose(-1, -2) @ r1) / 2)
    torch.testing.assert_close(aa_to_mat(mid), r0 @ half, atol=1e-9, rtol=0)
    total = _angle_between(aa0, aa1)
    torch.testing.assert_close(_angle_between(aa0, mid), total / 2, atol=1e-9, rtol=0)
    torch.testing.assert_close(_angle_between(mid, aa1), total / 2, atol=1e-9, rtol=0)


def test_slerp_takes_the_short_way_and_broadcasts():
    # 170 deg and -170 deg about z are 20 deg apart: the midpoint is 180 deg, not 0 deg
    aa0 = torch.tensor([0.0, 0.0, math.radians(170)], dtype=D)
    aa1 = torch.tensor([0.0, 0.0, math.radians(-170)], dtype=D)
    mid = slerp_aa(aa0, aa1, torch.tensor(0.5, dtype=D))
    assert abs(mid.norm().item() - math.pi) < 1e-6
    # scalar angle along a trajectory: w (T,) against (T, 3) endpoints, and identical endpoints
    w = torch.linspace(0, 1, 7, dtype=D)
    aa = torch.tensor([0.3, -0.2, 0.1], dtype=D).expand(7, 3)
    torch.testing.assert_close(slerp_aa(aa, aa, w), aa, atol=1e-9, rtol=0)
    a = torch.zeros(7, 3, dtype=D)
    b = torch.tensor([0.0, 1.0, 0.0], dtype=D).expand(7, 3)
    torch.testing.assert_close(slerp_aa(a, b, w)[:, 1], w, atol=1e-9, rtol=0)


@pytest.mark.parametrize("deg", [0.0, 30.0, 90.0, -135.0, 180.0])
def test_yaw_matrix(deg):
    ang = torch.tensor(math.radians(deg), dtype=D)
    r = yaw_matrix(ang)
    assert r.shape == (3, 3)
    assert_rotation(r)
    torch.testing.assert_close(r, aa_to_mat(torch.stack([0 * ang, ang, 0 * ang])), atol=1e-12, rtol=0)
    torch.testing.assert_close(r[1], torch.tensor([0.0, 1.0, 0.0], dtype=D))  # y stays up


def test_yaw_matrix_direction_and_batch():
    r = yaw_matrix(torch.full((2, 4), math.pi / 2, dtype=D))
    assert r.shape == (2, 4, 3, 3)
    # a quarter turn about +y takes forward (+z) to +x
    torch.testing.assert_close(r @ torch.tensor([0.0, 0.0, 1.0], dtype=D),
                               torch.tensor([1.0, 0.0, 0.0], dtype=D).expand(2, 4, 3), atol=1e-12, rtol=0)


def test_conversions_match_an_independent_library(gen):
    """aa <-> matrix <-> quaternion against roma (the reference), near 0 and pi included; gradients finite at 0."""
    roma = pytest.importorskip("roma")
    from primal.body.rotations import aa_to_quat, mat_to_quat, quat_to_aa, quat_to_mat

    near_pi = random_aa(gen, 50)
    near_pi = near_pi / near_pi.norm(dim=-1, keepdim=True) * (math.pi - 1e-7)
    aa = torch.cat([random_aa(gen, 500), random_aa(gen, 50, max_angle=1e-5), torch.zeros(1, 3, dtype=D), near_pi])
    torch.testing.assert_close(aa_to_mat(aa), roma.rotvec_to_rotmat(aa), atol=1e-12, rtol=0)
    q = roma.rotvec_to_unitquat(aa)
    torch.testing.assert_close(aa_to_quat(aa), q, atol=1e-12, rtol=0)
    torch.testing.assert_close(quat_to_mat(q), roma.unitquat_to_rotmat(q), atol=1e-12, rtol=0)
    m = roma.rotvec_to_rotmat(aa)
    torch.testing.assert_close(quat_to_mat(mat_to_quat(m)), m, atol=1e-12, rtol=0)
    back = mat_to_aa(m)
    torch.testing.assert_close(aa_to_mat(back), m, atol=1e-10, rtol=0)
    torch.testing.assert_close(quat_to_aa(q)[:-50], aa[:-50], atol=1e-10, rtol=0)  # angle < pi: unique
    x = torch.zeros(2, 3, dtype=D, requires_grad=True)
    (aa_to_mat(x).sum() + mat_to_aa(aa_to_mat(x + 1e-9)).sum()).backward()
    assert torch.isfinite(x.grad).all()
