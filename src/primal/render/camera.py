"""A follow camera: the pelvis XZ smoothed without lag, at a fixed height, distance and view direction."""
from __future__ import annotations

import math

import numpy as np


def smooth_track(points_xz: np.ndarray, fps: float, seconds: float = 0.5) -> np.ndarray:
    """Points (T, 2) smoothed by a centred Gaussian of std ``seconds`` -> (T, 2).

    The whole motion is known when a video is rendered, so the filter can look ahead: it removes the
    gait's sway without lagging behind (a causal filter trails a 4 m/s runner by metres and loses
    it off the frame). The ends are padded by point reflection, which keeps a steady motion steady.
    """
    from scipy.ndimage import gaussian_filter1d

    p = np.asarray(points_xz, np.float64)
    sigma = max(float(seconds) * float(fps), 1e-6)
    pad = min(len(p) - 1, int(math.ceil(4 * sigma)))
    if pad < 1:
        return p.copy()
    ext = np.concatenate([2 * p[0] - p[pad:0:-1], p, 2 * p[-1] - p[-2:-pad - 2:-1]])
    return gaussian_filter1d(ext, sigma, axis=0, mode="nearest")[pad:pad + len(p)]


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """4x4 camera-to-world pose (OpenGL camera: looks down its -z, y up)."""
    eye, target = np.asarray(eye, np.float64), np.asarray(target, np.float64)
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, np.cross(back, right), back, eye
    return pose


def heading_of(root_orient: np.ndarray) -> float:
    """World yaw (radians, 0 = +z, +pi/2 = +x) of the body's forward (+z) axis at one frame."""
    from primal.render.bodymesh import _axis_angle_to_matrix

    from primal.rollout.goals import yaw_deg

    fwd = _axis_angle_to_matrix(np.asarray(root_orient, np.float64)) @ np.array([0.0, 0.0, 1.0])
    return math.radians(yaw_deg(fwd[0], fwd[2]))


class FollowCamera:
    """Camera poses along a motion: the eye at ``distance`` (horizontal) and ``height`` from the
    filtered pelvis, looking at it at ``target_height``, from a fixed world direction ``azimuth``
    (radians about +y, measured from the body's initial facing: 0 = in front)."""

    def __init__(self, pelvis: np.ndarray, fps: float, heading: float, distance: float = 4.0,
                 height: float = 1.4, target_height: float = 0.9, azimuth: float = math.radians(35.0),
                 smoothing_s: float = 0.5) -> None:
        self.track = smooth_track(np.asarray(pelvis)[:, [0, 2]], fps, smoothing_s)
        a = heading + azimuth
        self.offset = distance * np.array([math.sin(a), 0.0, math.cos(a)]) + np.array([0.0, height, 0.0])
        self.target_height = target_height

    def pose(self, t: int) -> np.ndarray:
        t = min(t, len(self.track) - 1)
        target = np.array([self.track[t, 0], self.target_height, self.track[t, 1]])
        return look_at(target + self.offset, target)
