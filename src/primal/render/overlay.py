"""Overlays: text labels (pixels, PIL) and arrows (scene geometry, trimesh)."""
from __future__ import annotations

import math

import numpy as np


def label_patch(text: str, height_px: int) -> np.ndarray:
    """An RGBA patch (h, w, 4) uint8: ``text`` in white on a dark rounded box, ``height_px`` tall."""
    from PIL import Image, ImageDraw, ImageFont

    size = max(8, int(height_px * 0.7))
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: fixed-size bitmap font
        font = ImageFont.load_default()
    probe = ImageDraw.Draw(Image.new("RGBA", (1, 1)))
    x0, y0, x1, y1 = probe.textbbox((0, 0), text, font=font)
    pad = max(2, height_px // 6)
    w, h = x1 - x0 + 2 * pad, max(height_px, y1 - y0 + 2 * pad)
    img = Image.new("RGBA", (w, h), (0, 0, 0, 0))
    d = ImageDraw.Draw(img)
    d.rounded_rectangle((0, 0, w - 1, h - 1), radius=pad, fill=(20, 20, 24, 190))
    d.text((pad - x0, (h - (y1 - y0)) // 2 - y0), text, font=font, fill=(255, 255, 255, 255))
    return np.asarray(img)


def blend(frame: np.ndarray, patch: np.ndarray, x: int, y: int) -> None:
    """Alpha-blend an RGBA ``patch`` into the RGB ``frame`` in place at (x, y) (clipped)."""
    h = min(patch.shape[0], frame.shape[0] - y)
    w = min(patch.shape[1], frame.shape[1] - x)
    if h <= 0 or w <= 0:
        return
    p = patch[:h, :w].astype(np.float32)
    a = p[..., 3:] / 255.0
    region = frame[y:y + h, x:x + w].astype(np.float32)
    frame[y:y + h, x:x + w] = (p[..., :3] * a + region * (1 - a)).astype(np.uint8)


def arrow_mesh(length: float, radius: float = 0.02, head: float = 0.25):
    """A trimesh arrow along +z from the origin: a shaft and a cone head (``head`` of the length)."""
    import trimesh

    length = max(float(length), 1e-3)
    h = min(length * head, 6 * radius) if length > 8 * radius else length * 0.5
    shaft = trimesh.creation.cylinder(radius=radius, height=length - h, sections=16)
    shaft.apply_translation([0, 0, (length - h) / 2])
    cone = trimesh.creation.cone(radius=2.2 * radius, height=h, sections=16)
    cone.apply_translation([0, 0, length - h])
    return trimesh.util.concatenate([shaft, cone])


def pose_along(start: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """4x4 pose putting an object's +z axis along ``direction`` with its origin at ``start``."""
    d = np.asarray(direction, np.float64)
    d = d / max(np.linalg.norm(d), 1e-12)
    ref = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(ref, d)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, np.cross(d, x), d, start
    return pose


def floor_direction(direction, num_frames: int, source: str = "goal_direction") -> np.ndarray:
    """A world XZ direction (2,) or per-frame (T, 2) -> unit (T, 2); a clear error for bad input."""
    d = np.asarray(direction, np.float64)
    if d.shape == (2,):
        d = np.broadcast_to(d, (num_frames, 2))
    if d.ndim != 2 or d.shape[1] != 2 or len(d) < 1:
        raise ValueError(f"{source} must be an XZ direction (2,) or per-frame (T, 2), got shape {d.shape}")
    if len(d) < num_frames:  # hold the last direction
        d = np.concatenate([d, np.repeat(d[-1:], num_frames - len(d), 0)])
    n = np.linalg.norm(d, axis=1, keepdims=True)
    if not np.isfinite(d).all() or (n < 1e-9).any():
        raise ValueError(f"{source} has zero or non-finite directions")
    return d[:num_frames] / n[:num_frames]


def yaw_pose(x: float, y: float, z: float, dir_xz: np.ndarray) -> np.ndarray:
    """4x4 pose at (x, y, z) turning +z onto the horizontal direction ``dir_xz``."""
    a = math.atan2(dir_xz[0], dir_xz[1])
    c, s = math.cos(a), math.sin(a)
    pose = np.eye(4)
    pose[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    pose[:3, 3] = x, y, z
    return pose
