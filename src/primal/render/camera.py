"""A follow camera: a critically damped filter on the pelvis XZ, fixed height, distance and view direction."""
from __future__ import annotations

import math

import numpy as np


def smooth_track(points_xz: np.ndarray, fps: float, omega: float = 2.5) -> np.ndarray:
    """Critically damped spring following (T, 2) points (starts on the first, at rest) -> (T, 2).

    ``omega`` (rad/s) sets the lag: about 1/omega s behind a steady walk, no overshoot, and no
    jitter from the gait's sway (frequencies above omega are damped).
    """
    dt = 1.0 / float(fps)
    pos = np.array(points_xz[0], np.float64)
    vel = np.zeros(2)
    out = np.empty((len(points_xz), 2))
    for t, target in enumerate(points_xz):
        # exact-in-time update of x'' = -2 w x' - w^2 (x - target) for a constant target over dt
        x0, v0 = pos - target, vel
        e = math.exp(-omega * dt)
        c = v0 + omega * x0
        pos = target + (x0 + c * dt) * e
        vel = (v0 - omega * c * dt) * e
        out[t] = pos
    return out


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

    fwd = _axis_angle_to_matrix(np.asarray(root_orient, np.float64)) @ np.array([0.0, 0.0, 1.0])
    return math.atan2(fwd[0], fwd[2])


class FollowCamera:
    """Camera poses along a motion: the eye at ``distance`` (horizontal) and ``height`` from the
    filtered pelvis, looking at it at ``target_height``, from a fixed world direction ``azimuth``
    (radians about +y, measured from the body's initial facing: 0 = in front)."""

    def __init__(self, pelvis: np.ndarray, fps: float, heading: float, distance: float = 4.0,
                 height: float = 1.4, target_height: float = 0.9, azimuth: float = math.radians(35.0),
                 omega: float = 2.5) -> None:
        self.track = smooth_track(np.asarray(pelvis)[:, [0, 2]], fps, omega)
        a = heading + azimuth
        self.offset = distance * np.array([math.sin(a), 0.0, math.cos(a)]) + np.array([0.0, height, 0.0])
        self.target_height = target_height

    def pose(self, t: int) -> np.ndarray:
        t = min(t, len(self.track) - 1)
        target = np.array([self.track[t, 0], self.target_height, self.track[t, 1]])
        return look_at(target + self.offset, target)
