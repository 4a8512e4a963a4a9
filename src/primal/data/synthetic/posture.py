"""Posture: the per-sequence and slowly drifting joint offsets that give every body joint the range
of rotation real motion covers (the gait curves alone move hips, knees, shoulders and elbows about one
axis and hold collars, wrists and toes still).

Each sequence draws an expressiveness ``e`` ~ U(0, 1); every joint axis then gets an offset ``e * U(lo,
hi)`` from :data:`RANGES` (degrees, left-side convention, the right side mirrored; left and right are
drawn apart, so postures are asymmetric). ``drift`` joints re-draw their offset every 2.5-7 s (smoothly
joined; the arms at a per-sequence pace, from quick gestures to slow changes) and wander around it by a
slow noise of up to 15 % of their range; ``static`` joints (hips and knees, whose changes would slide a
planted foot) keep one offset per sequence, as does the pelvis's tilt (taken back at the hips). Over the corpus the
offsets reach about 0.9 of each range at the 99.5th percentile, so these ranges are what the corpus
covers: generous limits of everyday human motion, checked against real clips by
``pipelines/corpus_coverage.py`` (docs/data.md#corpus-coverage).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

# joint name: (left joint, right joint or None, (x, y, z) ranges (lo, hi) deg, static?)
RANGES: dict[str, tuple[int, int | None, tuple[tuple[float, float], ...], bool]] = {
    "hip": (1, 2, ((-25, 12), (-25, 45), (-22, 35)), True),
    "knee": (4, 5, ((-12, 4), (-32, 32), (-25, 20)), True),
    "spine1": (3, None, ((-30, 50), (-15, 15), (-20, 20)), False),
    "spine2": (6, None, ((-45, 30), (-15, 15), (-25, 20)), False),
    "spine3": (9, None, ((-20, 55), (-10, 10), (-15, 15)), False),
    "toe": (10, 11, ((-75, 30), (-30, 28), (-40, 45)), False),
    "neck": (12, None, ((-40, 40), (-35, 35), (-30, 30)), False),
    "collar": (13, 14, ((-28, 18), (-55, 28), (-50, 50)), False),
    "head": (15, None, ((-32, 35), (-35, 35), (-25, 25)), False),
    "shoulder": (16, 17, ((-30, 30), (-65, 50), (-15, 110)), False),
    "elbow": (18, 19, ((-50, 50), (-55, 55), (-45, 45)), False),
    "wrist": (20, 21, ((-60, 40), (-20, 20), (-50, 50)), False),
}
FOOT_SWING = ((-20, 20), (-15, 15), (-25, 25))   # extra foot pitch, yaw and roll in swing (deg)
PELVIS_TILT = ((-15, 30), (-15, 15))   # pelvis pitch (forward +) and roll (deg), per sequence; the hips take
                                        # it back, so the legs (and the planted feet) do not move
GESTURES = ("collar", "shoulder", "elbow", "wrist")   # their offsets change at a per-sequence pace:
GESTURE_SECONDS = (0.12, 0.6)                          # the smoothing (s) of a re-drawn offset
POSTURE_SECONDS = 0.6                                  # ... and of every other joint's
WANDER = 0.15            # drift joints wander by up to this share of their range
REDRAW_SECONDS = (2.5, 7.0)


@dataclass
class Posture:
    """Offsets (T, 22, 3) in degrees (x, y, z; the right side already mirrored) and the extra swing
    rotation of each foot (T, 2, 3): pitch, yaw, roll in degrees, left convention."""

    offsets: np.ndarray
    foot_swing: np.ndarray
    pelvis_tilt: tuple[float, float] = (0.0, 0.0)   # deg (pitch, roll), constant over the sequence

    @classmethod
    def none(cls, n: int) -> "Posture":
        return cls(np.zeros((n, 22, 3)), np.zeros((n, 2, 3)))


def _drift(rng: np.random.Generator, n: int, fps: float, lo: float, hi: float, e: float,
           smooth: float = POSTURE_SECONDS) -> np.ndarray:
    """(n,) offset: targets e * U(lo, hi) re-drawn every few seconds, smoothly joined, plus a slow wander."""
    if hi <= lo:
        return np.full(n, lo)
    out = np.empty(n)
    k = 0
    while k < n:
        length = max(1, int(rng.uniform(*REDRAW_SECONDS) * fps))
        out[k:k + length] = e * rng.uniform(lo, hi)
        k += length
    out = gaussian_filter1d(out, smooth * fps, mode="nearest")
    t = np.arange(n) / fps
    f, ph = rng.uniform(0.08, 0.5, 2), rng.uniform(0.0, 2 * np.pi, 2)
    wander = 0.5 * (np.sin(2 * np.pi * f[0] * t + ph[0]) + np.sin(2 * np.pi * f[1] * t + ph[1]))
    return out + WANDER * e * 0.5 * (hi - lo) * wander


def sample_posture(rng: np.random.Generator, n: int, fps: float, legs: bool = True) -> Posture:
    """One sequence's posture (module docstring). ``legs=False`` leaves hips and knees at their gait angles
    (sequences with jumps: in a deep crouch a rotated thigh would slide its planted foot)."""
    e = float(rng.uniform(0.0, 1.0))
    gesture = float(rng.uniform(*GESTURE_SECONDS))
    off = np.zeros((n, 22, 3))
    for name, (left, right, ranges, static) in RANGES.items():
        if static and not legs:
            rng.uniform(size=2 * len(ranges))     # the same draws either way: the rest of the posture is unchanged
            continue
        smooth = gesture if name in GESTURES else POSTURE_SECONDS
        for side, j in enumerate((left, right)):
            if j is None:
                continue
            for axis, (lo, hi) in enumerate(ranges):
                v = np.full(n, e * rng.uniform(lo, hi)) if static else _drift(rng, n, fps, lo, hi, e, smooth)
                off[:, j, axis] = -v if side == 1 and axis > 0 else v   # mirrored through the sagittal plane
    swing = np.zeros((n, 2, 3))
    for side in range(2):
        for axis, (lo, hi) in enumerate(FOOT_SWING):
            swing[:, side, axis] = _drift(rng, n, fps, lo, hi, e)
    tilt = tuple(e * float(rng.uniform(lo, hi)) for lo, hi in PELVIS_TILT)
    return Posture(off, swing, tilt if legs else (0.0, 0.0))
