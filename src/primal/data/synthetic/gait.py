"""Gait curves: joint angles over the phase of one leg, walk/run blends, and which foot carries."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.interpolate import CubicSpline

# Gait curves: degrees over the phase of one leg (0 = its heel strike). Flexion positive for hip
# and knee; foot pitch is the foot's angle to the ground, toes up positive.
S_WALK, S_RUN = 0.62, 0.36   # stance fraction of the cycle (walk: double support; run: flight)

_WALK = {
    "hip": ((0.0, 28), (0.1, 25), (0.3, 9), (0.5, -11), (0.6, -6), (0.72, 15), (0.85, 31), (0.95, 29)),
    "knee": ((0.0, 4), (0.12, 16), (0.3, 6), (0.45, 6), (0.55, 22), (0.62, 38), (0.72, 60), (0.82, 44),
             (0.92, 12), (0.97, 4)),
    "foot": ((0.0, 12), (0.06, 3), (0.12, 0), (0.4, 0), (0.5, -7), (0.58, -22), (0.63, -30), (0.7, -18),
             (0.78, 2), (0.9, 10)),
}
_RUN = {
    "hip": ((0.0, 35), (0.15, 16), (0.36, -16), (0.5, -2), (0.65, 38), (0.82, 52), (0.93, 40)),
    "knee": ((0.0, 22), (0.12, 40), (0.25, 30), (0.36, 18), (0.5, 72), (0.62, 105), (0.78, 72), (0.9, 32),
             (0.97, 22)),
    "foot": ((0.0, 5), (0.08, 0), (0.2, 0), (0.3, -14), (0.36, -32), (0.45, -25), (0.6, -2), (0.8, 6)),
}


@lru_cache(maxsize=None)
def _curve(gait: str, name: str) -> CubicSpline:
    keys = (_WALK if gait == "walk" else _RUN)[name]
    x = np.array([k[0] for k in keys] + [1.0])
    y = np.array([k[1] for k in keys] + [keys[0][1]], dtype=np.float64)
    return CubicSpline(x, y, bc_type="periodic")


@lru_cache(maxsize=None)
def _curve_mean(gait: str, name: str) -> float:
    p = np.linspace(0.0, 1.0, 400, endpoint=False)
    return float(_curve(gait, name)(p).mean())


def _warp(p: np.ndarray, s: np.ndarray, s_ref: float) -> np.ndarray:
    """Map a phase with stance fraction ``s`` onto a curve keyed with stance fraction ``s_ref``."""
    return np.where(p < s, p * (s_ref / s), s_ref + (p - s) * ((1.0 - s_ref) / (1.0 - s)))


def _leg_curve(name: str, p: np.ndarray, s: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Walk/run blend ``g`` of a gait curve at leg phase ``p`` (degrees at amplitude 1)."""
    walk = _curve("walk", name)(_warp(p, s, S_WALK))
    run = _curve("run", name)(_warp(p, s, S_RUN))
    return (1.0 - g) * walk + g * run


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _master(p_own: np.ndarray, p_other: np.ndarray, c_own: np.ndarray, c_other: np.ndarray,
            direction: np.ndarray | float = 1.0) -> np.ndarray:
    """Whether a leg carries the body: in contact, and the later one down in double support (walking
    backwards, ``direction`` -1, the phase runs down: the later one down has the larger phase)."""
    later = np.where(np.asarray(direction) < 0, p_own > p_other, p_own < p_other)
    return c_own & (~c_other | later)


def _swing_weight(p: np.ndarray, s: np.ndarray) -> np.ndarray:
    """0 in stance, rising to 1 at mid-swing and back to 0 at the next contact."""
    return np.where(p < s, 0.0, np.sin(np.pi * np.clip((p - s) / (1.0 - s), 0.0, 1.0)))


def _foot_yaw(p: np.ndarray, s: np.ndarray, heading: np.ndarray, lead: np.ndarray) -> np.ndarray:
    """Yaw of one foot (rad): held from heel strike to toe-off, turning during swing towards the
    heading it will land with (``heading + lead``, the heading expected at mid-stance)."""
    n = p.shape[0]
    target = heading + lead
    strike = np.zeros(n, bool)
    strike[1:] = np.abs(p[1:] - p[:-1]) > 0.5                              # the phase wrapped
    last = np.maximum.accumulate(np.where(strike, np.arange(n), 0))
    held = target[last]
    swing = np.where(p < s, 0.0, _smoothstep((p - s) / (1.0 - s)))
    return held + swing * (target - held)
