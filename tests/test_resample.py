"""Exact resampling: output times k / fps, endpoints and duration kept, slerp + linear interpolation."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from primal.data.clip import Motion
from primal.data.resample import resample, sample_points

AXES = np.random.default_rng(0).normal(size=(22, 3))
AXES /= np.linalg.norm(AXES, axis=1, keepdims=True)  # one rotation axis per joint
OMEGA = np.linspace(0.2, 2.0, 22)                     # rad/s, small enough to stay below pi


def analytic(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translation (T, 3) linear in t; rotations (T, 22, 3) at constant angular velocity."""
    transl = np.stack([t, 2 * t, -0.5 * t + 1], 1)
    return transl, (OMEGA * t[:, None])[..., None] * AXES


def make(src_fps: float, num_frames: int) -> Motion:
    transl, aa = analytic(np.arange(num_frames) / src_fps)
    return Motion(transl.astype(np.float32), aa[:, 0].astype(np.float32), aa[:, 1:].astype(np.float32),
                  np.zeros(16, np.float32), fps=src_fps, source_fps=src_fps)


def rot_err(a: np.ndarray, b: np.ndarray) -> float:
    """Largest angle (rad) between two sets of axis-angle rotations."""
    ra, rb = Rotation.from_rotvec(a.reshape(-1, 3)), Rotation.from_rotvec(b.reshape(-1, 3))
    return float(np.max((ra.inv() * rb).magnitude()))


@pytest.mark.parametrize("src_fps,num_frames,expect", [(120.0, 241, 61), (100.0, 201, 61), (60.0, 7, 4),
                                                       (250.0, 501, 61), (59.94, 120, 60)])
def test_times_are_k_over_30_and_match_analytic(src_fps, num_frames, expect):
    m = make(src_fps, num_frames)
    out = resample(m, 30.0)
    assert out.num_frames == expect and out.fps == 30.0 and out.source_fps == src_fps
    transl, aa = analytic(np.arange(expect) / 30.0)
    np.testing.assert_allclose(out.transl, transl, atol=1e-5)
    assert rot_err(np.concatenate([out.root_orient[:, None], out.body_pose], 1), aa) < 1e-5
    assert out.transl.dtype == out.root_orient.dtype == out.body_pose.dtype == np.float32
    assert any("resampled" in n for n in out.notes)


@pytest.mark.parametrize("src_fps", [120.0, 100.0])
def test_duration_and_endpoints_preserved(src_fps):
    m = make(src_fps, int(2 * src_fps) + 1)        # exactly 2 s
    out = resample(m, 30.0)
    assert out.duration == pytest.approx(m.duration) == pytest.approx(2.0)
    np.testing.assert_allclose(out.transl[[0, -1]], m.transl[[0, -1]], atol=1e-6)
    ends = np.concatenate([out.root_orient[:, None], out.body_pose], 1)[[0, -1]]
    assert rot_err(ends, np.concatenate([m.root_orient[:, None], m.body_pose], 1)[[0, -1]]) < 1e-6


def test_120_to_30_picks_every_fourth_frame():
    i0, w = sample_points(121, 120.0, 30.0)
    np.testing.assert_array_equal(i0[:-1], np.arange(0, 120, 4))
    assert i0[-1] == 119 and w[-1] == pytest.approx(1.0) and np.allclose(w[:-1], 0)


def test_duration_not_a_multiple_of_the_output_step_is_floored():
    i0, w = sample_points(100, 100.0, 30.0)        # 0.99 s -> frames at 0 .. 29/30 s
    assert len(i0) == 30 and (i0[-1] + w[-1]) / 100 == pytest.approx(29 / 30)


def test_same_rate_is_identity_and_one_frame_stays_one_frame():
    m = make(30.0, 10)
    out = resample(m, 30.0)
    np.testing.assert_array_equal(out.transl, m.transl)
    assert resample(make(120.0, 1), 30.0).num_frames == 1


def test_slerp_takes_the_short_way_round():
    # pi - 0.1 and pi + 0.1 about x (stored as -(pi - 0.1)): the midpoint is pi about x, not identity
    a = np.zeros((2, 22, 3), np.float32)
    a[0, :, 0], a[1, :, 0] = np.pi - 0.1, -(np.pi - 0.1)
    m = Motion(np.zeros((2, 3), np.float32), a[:, 0], a[:, 1:], np.zeros(16, np.float32), fps=15.0, source_fps=15.0)
    out = resample(m, 30.0)
    assert out.num_frames == 3
    assert rot_err(out.root_orient[1:2], np.array([[np.pi, 0, 0]])) < 1e-5
