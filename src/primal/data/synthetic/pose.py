"""Posing: per-frame controls and a subject's style -> joint rotations, FK at zero translation,
foot soles, contacts and stance weights."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from primal.body.kinematics import forward_kinematics
from primal.data.synthetic.common import _DEG, _rx, _ry, _rz
from primal.data.synthetic.gait import S_RUN, S_WALK, _curve_mean, _foot_yaw, _leg_curve, _master, _swing_weight
from primal.data.synthetic.posture import Posture


# --------------------------------------------------------------------------------------------
# Controls: everything the pose depends on, per frame

@dataclass
class _Controls:
    """Per-frame driving signals (all (T,) unless noted); angles in degrees unless noted."""

    p_left: np.ndarray          # gait phase of each leg, [0, 1)
    p_right: np.ndarray
    amp: np.ndarray             # gait amplitude (0 = standing)
    run: np.ndarray             # walk (0) .. run (1)
    idle: np.ndarray            # idle weight (1 = standing still)
    heading: np.ndarray         # rad, yaw of the path
    speed: np.ndarray           # m/s requested (negative walking backwards)
    lean_roll: np.ndarray       # rad, lean into turns
    lean_pitch: np.ndarray      # rad, forward lean to speed up (backward to slow down) along the path
    shift: np.ndarray           # weight shift, -1 (on left foot) .. 1 (on right foot)
    noise: np.ndarray           # (T, 10) slow idle noise in [-1, 1]
    jump: dict[str, np.ndarray]  # overlay channels (deg): root_pitch hip knee foot shoulder elbow spine
    airborne: np.ndarray        # bool: a jump's flight
    v_air: np.ndarray           # (T, 2) horizontal x/z velocity in flight, m/s
    turn_lead: np.ndarray       # rad, heading change expected until mid-stance (feet are placed for it)
    direction: np.ndarray       # +1 walking forwards, -1 backwards (the gait phase runs backwards)
    posture: Posture            # joint offsets and the feet's swing rotation (primal.data.synthetic.posture)


_JUMP_CHANNELS = ("root_pitch", "hip", "knee", "foot", "shoulder", "elbow", "spine")


def _zero_controls(n: int) -> _Controls:
    z = np.zeros(n)
    return _Controls(z, (z + 0.5) % 1.0, z, z, z, z, z, z, z, z, np.zeros((n, 10)),
                     {k: z for k in _JUMP_CHANNELS}, np.zeros(n, bool), np.zeros((n, 2)), z, z + 1.0,
                     Posture.none(n))


@dataclass(frozen=True)
class _Style:
    """Per-sequence manner of walking: multipliers and offsets on the gait curves."""

    cadence: float = 1.0
    arm_swing: float = 1.0
    arm_lower: float = 72.0   # deg, shoulders lowered from the T-pose
    toe_out: float = 6.0      # deg
    lean: float = 0.0         # deg, extra trunk lean
    pelvis: float = 1.0       # pelvis rotation/obliquity multiplier
    knee_lift: float = 1.0    # knee flexion multiplier
    push_off: float = 1.0     # toe-off plantarflexion multiplier
    head_bob: float = 1.0     # head and neck motion multiplier

    @classmethod
    def sample(cls, rng: np.random.Generator) -> "_Style":
        return cls(cadence=rng.uniform(0.85, 1.15), arm_swing=rng.uniform(0.3, 1.7),
                   arm_lower=rng.uniform(60.0, 82.0), toe_out=rng.uniform(-3.0, 16.0),
                   lean=rng.uniform(-4.0, 10.0), pelvis=rng.uniform(0.5, 1.6),
                   knee_lift=rng.uniform(0.8, 1.3), head_bob=rng.uniform(0.5, 2.0), push_off=rng.uniform(0.8, 2.2))


def _set(ang: np.ndarray, j: int, x=0.0, y=0.0, z=0.0) -> None:
    ang[:, j, 0] += np.asarray(x) * _DEG
    ang[:, j, 1] += np.asarray(y) * _DEG
    ang[:, j, 2] += np.asarray(z) * _DEG


def _pair(ang: np.ndarray, jl: int, jr: int, left: tuple, right: tuple) -> None:
    """Set a left/right joint pair from (x, y, z) in the LEFT convention: the right side is mirrored
    through the sagittal plane (rotations about y and z change sign)."""
    _set(ang, jl, *left)
    _set(ang, jr, right[0], -np.asarray(right[1]), -np.asarray(right[2]))


# --------------------------------------------------------------------------------------------
# Posing

@dataclass
class _Posed:
    rotmats: np.ndarray    # (T, 22, 3, 3) local rotations (root first)
    joints: np.ndarray     # (T, 22, 3) FK at zero translation
    feet: np.ndarray       # (T, 2, 3, 3) global rotation of each foot (ankle joint)
    soles: np.ndarray      # (T, 2, 3, 3) virtual heel/ball/toe points of each foot, zero translation
    contact: np.ndarray    # (T, 2) bool
    weight: np.ndarray     # (T, 2) stance weights (sum 1 where any contact)
    trailing: np.ndarray   # (T, 2) bool: in contact but not carrying (double support): held by IK
    phase: np.ndarray      # (T, 2) leg phases
    stance: np.ndarray     # (T,) stance fraction
    direction: np.ndarray  # (T,) +1 forwards, -1 backwards
    knee_off: np.ndarray   # (2, 3, 3) each knee's constant off-axis rotation (R_knee = Rx(flexion) @ knee_off)


def _sole_offsets(rest: np.ndarray) -> np.ndarray:
    """(2, 3, 3) heel / ball / toe-tip points, relative to each ankle (heel, ball) or foot joint (toe),
    in the rest frame. The sole is 1.7 cm below the foot joint."""
    out = np.zeros((2, 3, 3))
    for k, (ankle, foot) in enumerate(((7, 10), (8, 11))):
        a, f = rest[ankle], rest[foot]
        sole_y = f[1] - 0.017
        out[k, 0] = np.array([a[0], sole_y, a[2] - 0.045]) - a
        out[k, 1] = np.array([f[0], sole_y, f[2]]) - a
        out[k, 2] = np.array([0.0, -0.017, 0.05])
    return out


def _fk(rot: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """Joints (T, 22, 3) at zero translation: the project's batched FK, in float64."""
    n = rot.shape[0]
    return forward_kinematics(torch.from_numpy(rest), torch.from_numpy(rot),
                              torch.zeros(n, 3, dtype=torch.float64)).numpy()


def _soles(joints: np.ndarray, feet: np.ndarray, heading_feet: np.ndarray, offs: np.ndarray) -> np.ndarray:
    """(T, 2, 3, 3) sole points. Heel and ball move with the foot; the toe tip bends at the toes
    (it stays level with the toes pointing along the foot's yaw), so a raised heel rests on the ball."""
    out = np.empty(joints.shape[:1] + (2, 3, 3))
    for k, (ankle, foot) in enumerate(((7, 10), (8, 11))):
        out[:, k, :2] = joints[:, ankle, None, :] + np.einsum("tij,pj->tpi", feet[:, k], offs[k, :2])
        out[:, k, 2] = joints[:, foot] + np.einsum("tij,j->ti", _ry(heading_feet[:, k]), offs[k, 2])
    return out


def _pose(c: _Controls, style: _Style, rest: np.ndarray) -> _Posed:
    """Joint rotations for every frame, FK at zero translation, contacts and stance weights."""
    n = c.amp.shape[0]
    g, a, u = c.run, c.amp, c.idle
    s = S_WALK * (1.0 - g) + S_RUN * g
    ga, gk, gf = a, np.power(np.maximum(a, 0.0), 0.4), np.power(np.maximum(a, 0.0), 0.6)

    # --- legs (gait)
    hip_l0, hip_r0 = _leg_curve("hip", c.p_left, s, g), _leg_curve("hip", c.p_right, s, g)
    hip_l, hip_r = ga * hip_l0, ga * hip_r0
    gk = gk * style.knee_lift
    knee_l, knee_r = gk * _leg_curve("knee", c.p_left, s, g), gk * _leg_curve("knee", c.p_right, s, g)
    foot_l, foot_r = (gf * _leg_curve("foot", p, s, g) for p in (c.p_left, c.p_right))
    foot_l, foot_r = (np.where(f < 0.0, style.push_off * f, f) for f in (foot_l, foot_r))
    hip_mean = (1.0 - g) * _curve_mean("walk", "hip") + g * _curve_mean("run", "hip")

    # --- idle layer: weight shift (legs tilt in parallel about z), unloaded knee bends, sway
    ws = c.shift * u
    on_r, on_l = np.maximum(ws, 0.0), np.maximum(-ws, 0.0)   # weight on the right / left foot
    nz = c.noise * u[:, None]

    # --- jump overlay
    jp = c.jump
    hip_l = hip_l + jp["hip"] + 3.5 * on_r
    hip_r = hip_r + jp["hip"] + 3.5 * on_l
    knee_l = knee_l + jp["knee"] + 7.0 * on_r
    knee_r = knee_r + jp["knee"] + 7.0 * on_l
    foot_l = foot_l + jp["foot"]
    foot_r = foot_r + jp["foot"]

    # feet keep the yaw they were put down with while in stance (a turning walker does not twist the
    # stance foot on the floor); in swing they turn to where they will land. The hips rotate the legs.
    yaw_l = _foot_yaw(c.p_left, s, c.heading, c.turn_lead)
    yaw_r = _foot_yaw(c.p_right, s, c.heading, c.turn_lead)
    sw = c.posture.foot_swing * np.stack([_swing_weight(c.p_left, s), _swing_weight(c.p_right, s)], 1)[..., None]
    body_yaw = c.heading

    ang = np.zeros((n, 22, 3))
    _pair(ang, 1, 2, (-hip_l, 0.0, 1.0), (-hip_r, 0.0, 1.0))        # slight abduction
    ang[:, 1, 1] += 0.8 * (yaw_l - body_yaw)                         # internal/external rotation
    ang[:, 2, 1] += 0.8 * (yaw_r - body_yaw)
    _set(ang, 1, z=3.5 * ws)                                          # parallel tilt: same rotation
    _set(ang, 2, z=3.5 * ws)
    _pair(ang, 4, 5, (knee_l, 0.0, 0.0), (knee_r, 0.0, 0.0))

    # --- pelvis (root), in degrees
    pel_yaw = -style.pelvis * ((1.0 - g) * 0.22 + g * 0.15) * 0.5 * (hip_l - hip_r) * (1.0 - u)
    pel_roll = style.pelvis * 3.0 * np.minimum(ga, 1.2) * np.cos(2 * np.pi * (c.p_left - 0.25)) * (1 - g * 0.4)
    root_pitch = 2.0 + 3.0 * g + jp["root_pitch"] + 0.8 * nz[:, 0]
    root_roll = pel_roll - 1.5 * ws + 0.6 * nz[:, 1] + c.lean_roll / _DEG
    # the pelvis' obliquity is taken up at the hips (legs stay upright), and the legs tilt a little
    # in parallel so the pelvis sways over the stance foot (a few cm)
    sway = -4.0 * np.minimum(ga, 1.2) * np.cos(2 * np.pi * (c.p_left - 0.25)) * (1 - 0.5 * g)
    _set(ang, 1, z=sway - pel_roll)
    _set(ang, 2, z=sway - pel_roll)

    # --- spine, neck, head
    lean = ((1.0 - g) * (2.0 + 2.5 * c.speed) + g * (6.0 + 1.5 * c.speed) + style.lean + jp["spine"]
            + c.lean_pitch / _DEG)
    twist = -0.3 * pel_yaw + 4.0 * nz[:, 2]
    bend = 2.0 * nz[:, 3]
    for j, share in ((3, 0.35), (6, 0.35), (9, 0.3)):
        _set(ang, j, x=share * lean, y=twist, z=share * bend)
    head_pitch = -0.5 * (lean + root_pitch - jp["root_pitch"] * 0.5) + 6.0 * nz[:, 5]
    bob = style.head_bob * 2.0 * np.minimum(ga, 1.2) * np.cos(4 * np.pi * c.p_left)
    _set(ang, 12, x=0.5 * head_pitch + bob, y=8.0 * style.head_bob * nz[:, 4])
    _set(ang, 15, x=0.5 * head_pitch - 0.5 * bob, y=12.0 * style.head_bob * nz[:, 4])

    # --- arms: counter-swing (left arm with the right leg), elbows bent, more when running
    arm_gain = style.arm_swing * ((1.0 - g) * 0.8 + g * 1.1) * (1.0 - u)
    sh_l = arm_gain * (hip_r - ga * hip_mean) + jp["shoulder"] + 6.0 * nz[:, 6]
    sh_r = arm_gain * (hip_l - ga * hip_mean) + jp["shoulder"] + 6.0 * nz[:, 7]
    lower = style.arm_lower - 8.0 * g
    base_elbow = (1.0 - g) * (12.0 + 10.0 * np.minimum(ga, 1.5)) + g * 85.0 + 6.0 * (1.0 + nz[:, 8]) + jp["elbow"]
    el_l = base_elbow + 0.25 * np.maximum(sh_l, 0.0)
    el_r = base_elbow + 0.25 * np.maximum(sh_r, 0.0)
    _pair(ang, 13, 14, (0.0, 0.0, -4.0), (0.0, 0.0, -4.0))
    _pair(ang, 16, 17, (-sh_l, 0.0, -lower), (-sh_r, 0.0, -lower))
    _pair(ang, 18, 19, (0.0, -el_l, 0.0), (0.0, -el_r, 0.0))
    _pair(ang, 20, 21, (0.0, 0.0, -5.0), (0.0, 0.0, -5.0))
    # --- toes bend while the heel is up, and the posture layer on every joint
    _pair(ang, 10, 11, (np.minimum(foot_l, 0.0), 0.0, 0.0), (np.minimum(foot_r, 0.0), 0.0, 0.0))
    ang += c.posture.offsets * _DEG

    # --- compose: R = Rx(x) Rz(z) Ry(y) per joint; root = Ry(heading + yaw) Rx(pitch) Rz(roll)
    rot = _rx(ang[..., 0]) @ _rz(ang[..., 2]) @ _ry(ang[..., 1])            # (T, 22, 3, 3)
    rot[:, 0] = _ry(c.heading + pel_yaw * _DEG) @ _rx(root_pitch * _DEG) @ _rz(root_roll * _DEG)
    # the posture's pelvis tilt: the upper body follows it, the hips take it back (the legs keep their globals)
    tilt = _rx(np.asarray(c.posture.pelvis_tilt[0] * _DEG)) @ _rz(np.asarray(c.posture.pelvis_tilt[1] * _DEG))
    rot[:, 0] = rot[:, 0] @ tilt
    rot[:, 1], rot[:, 2] = tilt.T @ rot[:, 1], tilt.T @ rot[:, 2]

    # --- ankles solved so each foot has its yaw (toed out) and the prescribed pitch
    feet = []
    for hip, knee, ankle, pitch, toe, yaw in ((1, 4, 7, foot_l, style.toe_out, yaw_l),
                                              (2, 5, 8, foot_r, -style.toe_out, yaw_r)):
        g_knee = rot[:, 0] @ rot[:, hip] @ rot[:, knee]
        k = len(feet)
        r_foot = (_ry(yaw + (toe + sw[:, k, 1]) * _DEG) @ _rx(-(pitch + sw[:, k, 0]) * _DEG)
                  @ _rz((1 - 2 * k) * sw[:, k, 2] * _DEG))
        rot[:, ankle] = np.swapaxes(g_knee, -1, -2) @ r_foot
        feet.append(r_foot)

    feet = np.stack(feet, 1)                                               # (T, 2, 3, 3)
    joints = _fk(rot, rest)
    yaw_feet = np.stack([yaw_l + style.toe_out * _DEG, yaw_r - style.toe_out * _DEG], 1)
    soles = _soles(joints, feet, yaw_feet, _sole_offsets(rest))

    # --- contacts and weights. Walking: the leg down last carries the body (weight 1), the other
    # one is held on the floor by IK until toe-off. Standing: weights follow the weight shift. As
    # soon as the legs really step the gait's weights take over (a blend would let both feet slide).
    c_l, c_r = c.p_left < s, c.p_right < s
    m_l = _master(c.p_left, c.p_right, c_l, c_r, c.direction)
    m_r = _master(c.p_right, c.p_left, c_r, c_l, c.direction)
    wg = np.stack([m_l, m_r], 1).astype(np.float64)
    uw = (u * np.clip(1.0 - a / 0.1, 0.0, 1.0))[:, None]
    wi = np.stack([0.5 - 0.45 * ws, 0.5 + 0.45 * ws], 1)
    w = uw * wi + (1.0 - uw) * wg
    contact = np.stack([c_l, c_r], 1) | (uw > 0.5)
    contact &= ~c.airborne[:, None]
    w = w * contact
    wsum = w.sum(1, keepdims=True)
    w = np.where(wsum > 0, w / np.where(wsum > 0, wsum, 1.0), 0.0)
    trailing = np.stack([c_l & m_r, c_r & m_l], 1) & (uw < 0.5) & contact
    knee_off = _rz(c.posture.offsets[0, (4, 5), 2] * _DEG) @ _ry(c.posture.offsets[0, (4, 5), 1] * _DEG)
    return _Posed(rot, joints, feet, soles, contact, w, trailing, np.stack([c.p_left, c.p_right], 1), s,
                  c.direction, knee_off)
