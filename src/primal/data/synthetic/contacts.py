"""Translation from contacts (stance feet pinned, soles on the floor, ballistic flights) and the
two-bone IK that holds the trailing foot in double support."""
from __future__ import annotations

import math

import numpy as np
import torch

from primal.body.rotations import aa_to_mat, mat_to_aa
from primal.data.synthetic.common import _DEG, GRAVITY, _rx
from primal.data.synthetic.gait import _smoothstep
from primal.data.synthetic.pose import _Posed, _sole_offsets, _soles


# --------------------------------------------------------------------------------------------
# Translation from contacts

def _runs(mask: np.ndarray) -> list[np.ndarray]:
    """Index arrays of the maximal runs of True in a boolean mask."""
    idx = np.flatnonzero(mask)
    return np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1) if idx.size else []


def _translation(posed: _Posed, fps: float, v_air: np.ndarray, start_xz: np.ndarray) -> np.ndarray:
    """Root translation (T, 3): stance feet pinned, lowest sole on the floor, ballistic flights."""
    j, n = posed.joints, posed.joints.shape[0]
    ground = posed.contact.any(1)                                          # (T,)
    pin = j[:, (10, 11)][..., (0, 2)]                                      # (T, 2, 2) x/z of the feet
    d = np.zeros((n, 2))
    if n > 1:
        # the foot down at t holds the step t-1 -> t (at take-off: the foot that was down at t-1);
        # only steps with no foot down at either end follow the flight velocity
        w = np.where(ground[1:, None], posed.weight[1:], posed.weight[:-1])   # (T-1, 2)
        d_ground = -np.einsum("tk,tkc->tc", w, pin[1:] - pin[:-1])
        either = ground[1:] | ground[:-1]
        d[1:] = np.where(either[:, None], d_ground, v_air[1:] / fps)
    xz = np.cumsum(d, axis=0)
    xz += start_xz - (xz[0] + j[0, 0, (0, 2)])

    # lowest sole on the floor; a trailing foot is left out (IK then holds it where it stands)
    sole_y = np.where(posed.trailing[:, :, None], np.inf, posed.soles[..., 1])
    y = -sole_y.min(axis=(1, 2))
    # at heel strike the trailing foot may still reach lower than the new one: start the double
    # support at the height that keeps the trailing foot on the floor and settle onto the new foot
    y_all = -posed.soles[..., 1].min(axis=(1, 2))
    for k in range(2):
        for r in _runs(posed.trailing[:, k]):
            lift = max(y_all[r[0]] - y[r[0]], 0.0)
            y[r] += lift * (1.0 - _smoothstep((r - r[0]) / len(r)))
    air = ~ground
    if air.any():
        for r in _runs(air):
            i0, i1 = r[0] - 1, r[-1] + 1
            if i0 < 0 or i1 >= n:
                continue                                                   # (never planned) keep floor contact
            t_f = (i1 - i0) / fps
            v0 = (y[i1] - y[i0]) / t_f + 0.5 * GRAVITY * t_f
            tau = (r - i0) / fps
            y[r] = np.maximum(y[i0] + v0 * tau - 0.5 * GRAVITY * tau ** 2, y[r])  # never below the floor
    return np.stack([xz[:, 0], y, xz[:, 1]], axis=1)


def _align(u: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(n, 3, 3) smallest rotations taking directions ``u`` onto ``t`` (both (n, 3), any length)."""
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    t = t / np.linalg.norm(t, axis=-1, keepdims=True)
    k = np.cross(u, t)
    c = (u * t).sum(-1)
    kx = np.zeros(u.shape[:-1] + (3, 3))
    kx[..., 0, 1], kx[..., 0, 2], kx[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    kx -= np.swapaxes(kx, -1, -2)
    return np.eye(3) + kx + kx @ kx / (1.0 + np.maximum(c, -0.999))[..., None, None]


_LEGS = ((1, 4, 7, 10), (2, 5, 8, 11))   # hip, knee, ankle, foot joints of the left and right leg
_RELEASE = 0.12                           # cycle fraction after toe-off over which the IK fades out


def _hold_trailing(posed: _Posed, transl: np.ndarray, rest: np.ndarray) -> _Posed:
    """Two-bone IK on the trailing leg in double support: its knee bends and its hip turns so the
    foot (joint 10/11) stays where it was when the other foot came down; after toe-off the
    correction fades out over the start of the swing. Returns the re-posed motion (FK redone)."""
    rot, joints = posed.rotmats.copy(), posed.joints.copy()
    n = rot.shape[0]
    changed = False
    for k, (hip, knee, ankle, foot) in enumerate(_LEGS):
        hold = posed.trailing[:, k]
        if not hold.any():
            continue
        changed = True
        start = np.zeros(n, bool)
        start[0] = hold[0]
        start[1:] = hold[1:] & ~hold[:-1]
        first = np.maximum.accumulate(np.where(start, np.arange(n), 0))
        ball = posed.joints[:, foot] + transl                              # world foot joints now
        target_ball = ball[first]
        idx = np.flatnonzero(hold)
        r0, r_h, r_f = rot[idx, 0], rot[idx, hip], posed.feet[idx, k]
        target = target_ball[idx] - np.einsum("nij,j->ni", r_f, rest[foot] - rest[ankle])
        hip_w = posed.joints[idx, hip] + transl[idx]
        t = np.einsum("nji,nj->ni", r0, target - hip_w)                    # in the pelvis frame
        off = posed.knee_off[k]                                            # R_knee = Rx(flexion) @ off
        b1, b2 = rest[knee] - rest[hip], off @ (rest[ankle] - rest[knee])
        a_ = b1[1] * b2[1] + b1[2] * b2[2]
        b_ = b1[2] * b2[1] - b1[1] * b2[2]
        c_ = 0.5 * ((t ** 2).sum(-1) - b1 @ b1 - b2 @ b2) - b1[0] * b2[0]
        kappa = np.arctan2(b_, a_) + np.arccos(np.clip(c_ / math.hypot(a_, b_), -1.0, 1.0))
        kappa = np.clip(kappa, 0.0, 150 * _DEG)
        leg = b1 + np.einsum("nij,j->ni", _rx(kappa), b2)
        new_h = _align(np.einsum("nij,nj->ni", r_h, leg), t) @ r_h
        # correction as (hip rotation, knee angle) deltas, to fade out after toe-off
        d_hip = np.zeros((n, 3, 3)) + np.eye(3)
        d_knee = np.zeros(n)
        d_hip[idx] = new_h @ np.swapaxes(r_h, -1, -2)
        flex = rot[:, knee] @ off.T                                        # Rx(flexion)
        old_k = np.arctan2(flex[idx, 2, 1], flex[idx, 1, 1])
        d_knee[idx] = kappa - old_k
        last = np.maximum.accumulate(np.where(hold, np.arange(n), -1))
        p = posed.phase[:, k]
        fade = np.where(hold, 1.0, 0.0)
        # the share of the swing since toe-off (walking backwards the phase runs down from 1)
        since = np.where(posed.direction > 0, p - posed.stance, 1.0 - p)
        after = ~hold & (last >= 0) & ~posed.contact[:, k] & (p >= posed.stance) & (since >= 0) \
            & (since < _RELEASE)
        fade[after] = 1.0 - _smoothstep(since[after] / _RELEASE)
        sel = np.flatnonzero(fade > 0)
        src = np.where(hold, np.arange(n), np.maximum(last, 0))[sel]
        dh = mat_to_aa(torch.from_numpy(d_hip[src])).numpy() * fade[sel, None]
        rot[sel, hip] = aa_to_mat(torch.from_numpy(dh)).numpy() @ rot[sel, hip]
        kap = np.arctan2(flex[sel, 2, 1], flex[sel, 1, 1]) + d_knee[src] * fade[sel]
        rot[sel, knee] = _rx(kap) @ off
        g_hip = rot[sel, 0] @ rot[sel, hip]
        g_knee = g_hip @ rot[sel, knee]
        rot[sel, ankle] = np.swapaxes(g_knee, -1, -2) @ posed.feet[sel, k]
        # re-pose this leg only (the rest of the body is unchanged)
        joints[sel, knee] = joints[sel, hip] + np.einsum("nij,j->ni", g_hip, rest[knee] - rest[hip])
        joints[sel, ankle] = joints[sel, knee] + np.einsum("nij,j->ni", g_knee, rest[ankle] - rest[knee])
        joints[sel, foot] = joints[sel, ankle] + np.einsum("nij,j->ni", posed.feet[sel, k], rest[foot] - rest[ankle])
    if not changed:
        return posed
    yaw = np.arctan2(posed.feet[:, :, 0, 2], posed.feet[:, :, 2, 2])      # yaw of each foot's forward axis
    soles = _soles(joints, posed.feet, yaw, _sole_offsets(rest))
    return _Posed(rot, joints, posed.feet, soles, posed.contact, posed.weight, posed.trailing, posed.phase,
                  posed.stance, posed.direction, posed.knee_off)
