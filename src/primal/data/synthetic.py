"""The embedded default dataset: procedurally generated, AMASS-layout SMPL-X N motion files.

THESE DATA ARE SYNTHETIC. They exist so that the whole pipeline (prepare -> train -> rollout ->
evaluate -> tables) runs anywhere, offline, with no licensed download. They are not motion
capture: every table produced from them measures the code path, not the method. Real results need
AMASS (https://amass.is.tue.mpg.de), read by the same reader from the same folder layout.

What is written
---------------
``<out_dir>/<Subset>/<subject>/<kind>_<idx>_stageii.npz`` with exactly the keys of an AMASS SMPL-X N
file: ``poses`` (T, 165) (root 0:3, body 3:66, jaw 66:69, eyes 69:75, hands 75:165; non-body zeros),
the split keys ``root_orient`` ``pose_body`` ``pose_hand`` ``pose_jaw`` ``pose_eye``, ``trans``,
``betas`` (16,), ``num_betas``, ``gender`` ('neutral'), ``surface_model_type`` ('smplx') and
``mocap_frame_rate`` (30, 60, 100 or 120: each file is generated at its own rate, so readers
exercise their resampling). Like raw AMASS the files are Z-up: motions are made in the project's
Y-up world (x left, y up, z forward of a body facing +z) and written through
:func:`primal.data.coords.yup_to_zup` with the pelvis rest P(beta) of the body model.
Training subsets borrow real AMASS names (``CMU``, ``BMLmovi``, ``ACCAD``); ``HumanEva`` and ``SFU``
hold the held-out test sequences, as in the paper. A ``synthetic_manifest.json`` at the root lists
every file with its kind, frame rate, betas and timed segments (requested speeds, turn rates, jumps);
readers ignore it (it is not a motion file).

How the motions are made
------------------------
Per frame, a planner gives a requested speed, heading rate, walk/run blend and an idle weight
(segments such as idle -> walk -> turn -> run -> stop -> jump, smoothly joined). A gait phase drives
periodic joint-angle curves (hips, knees, feet, pelvis, spine, counter-swinging arms) whose amplitude
grows with speed; the cadence and amplitude are chosen per subject from a one-cycle calibration of
the stride length their legs produce, so the walked speed matches the requested one. Ankles are
solved analytically so each foot has a prescribed pitch and the heading's yaw (feet flat in stance,
heel strike, toe-off). Forward kinematics (batched over frames) then gives the joints at zero
translation, and the translation is derived, not invented:
- horizontally, the stance foot (joints 10/11) is pinned: the root moves by minus the carrying
  foot's displacement, so stance feet do not skate; in double support the foot down last carries
  and a two-bone IK (hip + knee) holds the trailing foot where it stands until toe-off; in the air
  the root moves at the requested (running) or jump velocity;
- vertically, the lowest virtual sole point (heel, ball, toe under joints 7/8/10/11; the sole is
  1.7 cm below the foot joint) touches y = 0 while a foot is in contact, so nothing penetrates the
  floor; flight phases (running, jumps) follow a parabola under g = 9.81 between take-off and landing.
Idle standing adds slow sway, weight shifts (legs tilting in parallel, the loaded foot pinned) and
looking around. Jumps crouch, push off, fly ballistically (0.38-0.55 s) and land with absorption.
Known simplifications: the trailing foot of a fast walk (> ~1.5 m/s) may leave the floor a little
early (the IK runs out of leg), and a landing foot can hover up to a few cm for the first frames of
double support; turning walkers lose ~5% of the requested speed.
Body shapes: betas ~ N(0, 0.7^2) per subject (first 10; the 6 extra SMPL-X betas are zero).

Everything is deterministic for a seed (numpy ``Generator`` streams derived from the seed, subset
and index; no global random state), and fast: the ``cpu`` profile generates in seconds on one core.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from scipy.interpolate import CubicSpline
from scipy.ndimage import gaussian_filter1d

from primal.body.kinematics import forward_kinematics
from primal.body.models import BodyModel, MannequinBody
from primal.body.rotations import aa_to_mat, mat_to_aa
from primal.body.skeleton import NUM_BETAS
from primal.data.amass import amass_members
from primal.io_utils import atomic_path

__all__ = [
    "FRAME_RATES", "KINDS", "MANIFEST_NAME", "MIN_SECONDS", "PROFILES", "SyntheticProfile", "SyntheticSequence",
    "Segment", "TEST_SUBSETS", "TRAIN_SUBSETS", "amass_arrays", "generate_dataset", "generate_sequence",
    "sample_betas",
]

TRAIN_SUBSETS: tuple[str, ...] = ("CMU", "BMLmovi", "ACCAD")
TEST_SUBSETS: tuple[str, ...] = ("HumanEva", "SFU")
FRAME_RATES: tuple[float, ...] = (30.0, 60.0, 100.0, 120.0)
KINDS: tuple[str, ...] = ("walk", "run", "turn", "idle", "jump", "mixed")
MANIFEST_NAME = "synthetic_manifest.json"
SHAPE_BETAS = 10        # betas that carry shape here (the rest are zero)
BETA_STD = 0.7
GRAVITY = 9.81
MIN_SECONDS = 4.0       # shortest clip: room for a lead-in, one jump or a few steps, and a stop

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class SyntheticProfile:
    """How much to generate: sequences per subset, seconds per sequence (uniform in the range)."""

    sequences: dict[str, int]
    seconds: tuple[float, float]
    subjects: int = 4   # subjects per subset (sequences are dealt to them in turn)


PROFILES: dict[str, SyntheticProfile] = {
    # ~6 files of 6 s: what tests and CI use
    "smoke": SyntheticProfile({"CMU": 2, "BMLmovi": 1, "ACCAD": 1, "HumanEva": 1, "SFU": 1}, (6.0, 6.0), 2),
    # 60 files of 20-30 s: ~25 min, ~45 k frames once resampled to 30 fps
    "cpu": SyntheticProfile({"CMU": 18, "BMLmovi": 12, "ACCAD": 10, "HumanEva": 8, "SFU": 12}, (20.0, 30.0), 4),
}


@dataclass
class Segment:
    """One planned piece of a sequence, in seconds from the start; speeds in m/s, turn rate in deg/s."""

    type: str                 # idle | walk | run | jump
    start: float
    end: float
    speed: float = 0.0        # requested ground speed (0 for idle and jump)
    yaw_rate: float = 0.0     # requested heading rate, deg/s (positive turns left, towards +x)
    jump_distance: float = 0.0  # m, forward, jumps only
    flight_time: float = 0.0    # s, jumps only
    takeoff: float = 0.0        # s from the sequence start, jumps only
    landing: float = 0.0        # s from the sequence start, jumps only


@dataclass
class SyntheticSequence:
    """One generated clip: Y-up parameters (what was generated) and its plan."""

    kind: str
    fps: float
    betas: np.ndarray          # (16,)
    transl: np.ndarray         # (T, 3) Y-up
    root_orient: np.ndarray    # (T, 3) Y-up axis-angle
    body_pose: np.ndarray      # (T, 21, 3) axis-angle
    segments: list[Segment] = field(default_factory=list)

    @property
    def num_frames(self) -> int:
        return int(self.transl.shape[0])


# --------------------------------------------------------------------------------------------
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


def _master(p_own: np.ndarray, p_other: np.ndarray, c_own: np.ndarray, c_other: np.ndarray) -> np.ndarray:
    """Whether a leg carries the body: in contact, and the later one down in double support."""
    return c_own & (~c_other | (p_own < p_other))


# --------------------------------------------------------------------------------------------
# Rotations (numpy, float64, batched over leading dims)

def _rx(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(a.shape + (3, 3))
    m[..., 0, 0] = 1.0
    m[..., 1, 1], m[..., 1, 2], m[..., 2, 1], m[..., 2, 2] = c, -s, s, c
    return m


def _ry(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(a.shape + (3, 3))
    m[..., 1, 1] = 1.0
    m[..., 0, 0], m[..., 0, 2], m[..., 2, 0], m[..., 2, 2] = c, s, -s, c
    return m


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(a.shape + (3, 3))
    m[..., 2, 2] = 1.0
    m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1] = c, -s, s, c
    return m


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
    speed: np.ndarray           # m/s requested
    lean_roll: np.ndarray       # rad, lean into turns
    shift: np.ndarray           # weight shift, -1 (on left foot) .. 1 (on right foot)
    noise: np.ndarray           # (T, 10) slow idle noise in [-1, 1]
    jump: dict[str, np.ndarray]  # overlay channels (deg): root_pitch hip knee foot shoulder elbow spine
    airborne: np.ndarray        # bool: a jump's flight
    v_air: np.ndarray           # (T, 2) horizontal x/z velocity in flight, m/s
    turn_lead: np.ndarray       # rad, heading change expected until mid-stance (feet are placed for it)


_JUMP_CHANNELS = ("root_pitch", "hip", "knee", "foot", "shoulder", "elbow", "spine")


def _zero_controls(n: int) -> _Controls:
    z = np.zeros(n)
    return _Controls(z, (z + 0.5) % 1.0, z, z, z, z, z, z, z, np.zeros((n, 10)),
                     {k: z for k in _JUMP_CHANNELS}, np.zeros(n, bool), np.zeros((n, 2)), z)


@dataclass(frozen=True)
class _Style:
    """Per-subject manner: small multipliers and offsets on the gait curves."""

    cadence: float = 1.0
    arm_swing: float = 1.0
    arm_lower: float = 72.0   # deg, shoulders lowered from the T-pose
    toe_out: float = 6.0      # deg
    lean: float = 0.0         # deg, extra trunk lean
    pelvis: float = 1.0       # pelvis rotation/obliquity multiplier

    @classmethod
    def sample(cls, rng: np.random.Generator) -> "_Style":
        return cls(cadence=rng.uniform(0.93, 1.07), arm_swing=rng.uniform(0.7, 1.3),
                   arm_lower=rng.uniform(66.0, 78.0), toe_out=rng.uniform(2.0, 10.0),
                   lean=rng.uniform(-1.5, 2.5), pelvis=rng.uniform(0.7, 1.3))


def _set(ang: np.ndarray, j: int, x=0.0, y=0.0, z=0.0) -> None:
    ang[:, j, 0] += np.asarray(x) * _DEG
    ang[:, j, 1] += np.asarray(y) * _DEG
    ang[:, j, 2] += np.asarray(z) * _DEG


def _pair(ang: np.ndarray, jl: int, jr: int, left: tuple, right: tuple) -> None:
    """Set a left/right joint pair from (x, y, z) in the LEFT convention: the right side is mirrored
    through the sagittal plane (rotations about y and z change sign)."""
    _set(ang, jl, *left)
    _set(ang, jr, right[0], -np.asarray(right[1]), -np.asarray(right[2]))


def _foot_yaw(p: np.ndarray, s: np.ndarray, heading: np.ndarray, lead: np.ndarray) -> np.ndarray:
    """Yaw of one foot (rad): held from heel strike to toe-off, turning during swing towards the
    heading it will land with (``heading + lead``, the heading expected at mid-stance)."""
    n = p.shape[0]
    target = heading + lead
    strike = np.zeros(n, bool)
    strike[1:] = p[1:] < p[:-1]                                            # the phase wrapped
    last = np.maximum.accumulate(np.where(strike, np.arange(n), 0))
    held = target[last]
    swing = np.where(p < s, 0.0, _smoothstep((p - s) / (1.0 - s)))
    return held + swing * (target - held)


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
    knee_l, knee_r = gk * _leg_curve("knee", c.p_left, s, g), gk * _leg_curve("knee", c.p_right, s, g)
    foot_l, foot_r = gf * _leg_curve("foot", c.p_left, s, g), gf * _leg_curve("foot", c.p_right, s, g)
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
    lean = (1.0 - g) * (2.0 + 2.5 * c.speed) + g * (6.0 + 1.5 * c.speed) + style.lean + jp["spine"]
    twist = -0.3 * pel_yaw + 4.0 * nz[:, 2]
    bend = 2.0 * nz[:, 3]
    for j, share in ((3, 0.35), (6, 0.35), (9, 0.3)):
        _set(ang, j, x=share * lean, y=twist, z=share * bend)
    head_pitch = -0.5 * (lean + root_pitch - jp["root_pitch"] * 0.5) + 6.0 * nz[:, 5]
    _set(ang, 12, x=0.5 * head_pitch, y=8.0 * nz[:, 4])
    _set(ang, 15, x=0.5 * head_pitch, y=12.0 * nz[:, 4])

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

    # --- compose: R = Rx(x) Rz(z) Ry(y) per joint; root = Ry(heading + yaw) Rx(pitch) Rz(roll)
    rot = _rx(ang[..., 0]) @ _rz(ang[..., 2]) @ _ry(ang[..., 1])            # (T, 22, 3, 3)
    rot[:, 0] = _ry(c.heading + pel_yaw * _DEG) @ _rx(root_pitch * _DEG) @ _rz(root_roll * _DEG)

    # --- ankles solved so each foot has its yaw (toed out) and the prescribed pitch
    feet = []
    for hip, knee, ankle, pitch, toe, yaw in ((1, 4, 7, foot_l, style.toe_out, yaw_l),
                                              (2, 5, 8, foot_r, -style.toe_out, yaw_r)):
        g_knee = rot[:, 0] @ rot[:, hip] @ rot[:, knee]
        r_foot = _ry(yaw + toe * _DEG) @ _rx(-pitch * _DEG)
        rot[:, ankle] = np.swapaxes(g_knee, -1, -2) @ r_foot
        feet.append(r_foot)
    rot[:, 10] = rot[:, 11] = np.eye(3)

    feet = np.stack(feet, 1)                                               # (T, 2, 3, 3)
    joints = _fk(rot, rest)
    yaw_feet = np.stack([yaw_l + style.toe_out * _DEG, yaw_r - style.toe_out * _DEG], 1)
    soles = _soles(joints, feet, yaw_feet, _sole_offsets(rest))

    # --- contacts and weights. Walking: the leg down last carries the body (weight 1), the other
    # one is held on the floor by IK until toe-off. Standing: weights follow the weight shift. As
    # soon as the legs really step the gait's weights take over (a blend would let both feet slide).
    c_l, c_r = c.p_left < s, c.p_right < s
    m_l, m_r = _master(c.p_left, c.p_right, c_l, c_r), _master(c.p_right, c.p_left, c_r, c_l)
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
    return _Posed(rot, joints, feet, soles, contact, w, trailing, np.stack([c.p_left, c.p_right], 1), s)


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
        b1, b2 = rest[knee] - rest[hip], rest[ankle] - rest[knee]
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
        old_k = np.arctan2(rot[idx, knee, 2, 1], rot[idx, knee, 1, 1])
        d_knee[idx] = kappa - old_k
        last = np.maximum.accumulate(np.where(hold, np.arange(n), -1))
        p = posed.phase[:, k]
        fade = np.where(hold, 1.0, 0.0)
        after = ~hold & (last >= 0) & ~posed.contact[:, k] & (p >= posed.stance) \
            & (p < posed.stance + _RELEASE) & (np.arange(n) - last < n)
        fade[after] = 1.0 - _smoothstep((p[after] - posed.stance[after]) / _RELEASE)
        sel = np.flatnonzero(fade > 0)
        src = np.where(hold, np.arange(n), np.maximum(last, 0))[sel]
        dh = mat_to_aa(torch.from_numpy(d_hip[src])).numpy() * fade[sel, None]
        rot[sel, hip] = aa_to_mat(torch.from_numpy(dh)).numpy() @ rot[sel, hip]
        kap = np.arctan2(rot[sel, knee, 2, 1], rot[sel, knee, 1, 1]) + d_knee[src] * fade[sel]
        rot[sel, knee] = _rx(kap)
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
                  posed.stance)


# --------------------------------------------------------------------------------------------
# Stride calibration: how far one gait cycle carries the body, per amplitude and walk/run blend

_A_GRID = np.linspace(0.0, 2.0, 13)
_G_GRID = np.linspace(0.0, 1.0, 3)
_CAL_SAMPLES = 72


def _calibrate(rest: np.ndarray, style: _Style) -> np.ndarray:
    """(len(_G_GRID), len(_A_GRID)) ground distance covered by the pinned feet in one cycle (m)."""
    na, ng, m = len(_A_GRID), len(_G_GRID), _CAL_SAMPLES + 1
    gg, aa, pp = np.meshgrid(_G_GRID, _A_GRID, np.arange(m) / _CAL_SAMPLES, indexing="ij")
    c = _zero_controls(gg.size)
    c.p_left, c.p_right = pp.ravel() % 1.0, (pp.ravel() + 0.5) % 1.0
    c.amp, c.run = aa.ravel(), gg.ravel()
    posed = _pose(c, style, rest)
    pin = posed.joints[:, (10, 11), 2].reshape(ng, na, m, 2)               # forward (+z) of each foot
    wt = posed.weight.reshape(ng, na, m, 2)
    gr = posed.contact.any(1).reshape(ng, na, m)
    w = wt[:, :, 1:]
    dz = -(w * (pin[:, :, 1:] - pin[:, :, :-1])).sum(-1)
    dz = np.where(gr[:, :, 1:] & gr[:, :, :-1], dz, 0.0)          # stance only: flights go at the set speed
    dist = np.maximum(dz.sum(-1), 0.0)
    dist[:, 0] = 0.0
    return np.maximum.accumulate(dist + 1e-6 * np.arange(na), axis=1)      # strictly increasing in amp


def _cadence(v: np.ndarray, g: np.ndarray, style: _Style) -> np.ndarray:
    """Nominal stride frequency (Hz): walking 0.5 + 0.33 v (84-131 steps/min over 0.6-1.8 m/s),
    running 1.15 + 0.09 v (~165-180 steps/min over 2.5-4 m/s)."""
    return style.cadence * ((1.0 - g) * (0.5 + 0.33 * v) + g * (1.15 + 0.09 * v))


def _amplitude(v: np.ndarray, g: np.ndarray, table: np.ndarray, style: _Style) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame gait amplitude and stride frequency that cover ``v`` m/s with the subject's legs.

    In a running flight the body travels at the requested speed, so the stance part of a stride
    only has to cover the fraction 1 - 2 * flight of it."""
    s = S_WALK * (1.0 - g) + S_RUN * g
    flight = np.maximum(0.0, 0.5 - s)
    gi = g * (len(_G_GRID) - 1)
    i0 = np.clip(np.floor(gi).astype(int), 0, len(_G_GRID) - 2)
    lam = (gi - i0)[:, None]
    rows = (1.0 - lam) * table[i0] + lam * table[i0 + 1]                  # (T, A)
    f = _cadence(v, g, style)
    ground_v = v * (1.0 - 2.0 * flight)
    f = np.maximum(f, ground_v / rows[:, -1])                             # legs at their longest: step faster
    stride = ground_v / f
    k = np.clip((rows < stride[:, None]).sum(1), 1, len(_A_GRID) - 1)
    d0, d1 = rows[np.arange(len(v)), k - 1], rows[np.arange(len(v)), k]
    a = _A_GRID[k - 1] + (stride - d0) / (d1 - d0) * (_A_GRID[1] - _A_GRID[0])
    return np.clip(a, 0.0, _A_GRID[-1]), f


# --------------------------------------------------------------------------------------------
# Plans: timed segments per kind of sequence

def _fit(items: list[tuple], seconds: float, min_flex: float = 2.5) -> list[tuple[str, float, dict]]:
    """Lay out items (type, fixed_seconds | None, weight, params, optional) over ``seconds``.

    Fixed items keep their length, flexible ones share the rest by weight; optional flexible items
    are dropped from the end while they would get less than ``min_flex`` seconds each."""
    items = list(items)
    while True:
        fixed = sum(it[1] for it in items if it[1] is not None)
        flex = [it for it in items if it[1] is None]
        wsum = sum(it[2] for it in flex) or 1.0
        rest = seconds - fixed
        short = [it for it in flex if rest * it[2] / wsum < min_flex]
        optional = [i for i, it in enumerate(items) if it[4]]
        if (short or rest < 0) and optional:
            items.pop(optional[-1])
            continue
        break
    if rest < 0:  # only required items left and still too long: shrink the fixed ones, drop the rest
        scale = seconds / fixed
        return [(it[0], it[1] * scale, it[3]) for it in items if it[1] is not None]
    return [(it[0], it[1] if it[1] is not None else rest * it[2] / wsum, it[3]) for it in items]


def _jump_length(flight: float) -> float:
    """Seconds of a jump segment (lead-in, crouch, push, flight, absorb, recover, settle)."""
    return 0.25 + 0.45 + 0.22 + flight + 0.25 + 0.6 + 0.2


def _plan(kind: str, seconds: float, rng: np.random.Generator) -> list[Segment]:
    walk_v = lambda: float(rng.uniform(0.6, 1.8))            # noqa: E731
    run_v = lambda: float(rng.uniform(2.5, 4.0))             # noqa: E731
    turn = lambda lo, hi: float(rng.choice([-1, 1]) * rng.uniform(lo, hi))  # noqa: E731
    idle = lambda lo, hi: ("idle", float(rng.uniform(lo, hi)), 0, {}, False)  # noqa: E731

    def jump(optional=False):
        t = float(rng.uniform(0.38, 0.55))
        return ("jump", _jump_length(t), 0, {"flight_time": t, "jump_distance": float(rng.uniform(0.0, 0.9))},
                optional)

    if kind == "walk":
        items = [idle(1.0, 2.0), ("walk", None, 1.0, {"speed": walk_v()}, False),
                 ("walk", None, 1.0, {"speed": walk_v(), "yaw_rate": turn(15, 40)}, True),
                 ("walk", None, 1.0, {"speed": walk_v()}, True), idle(1.0, 1.5)]
    elif kind == "run":
        items = [idle(0.8, 1.2), ("walk", None, 0.5, {"speed": walk_v()}, True),
                 ("run", None, 1.0, {"speed": run_v()}, False),
                 ("run", None, 1.0, {"speed": run_v(), "yaw_rate": turn(10, 30)}, True),
                 ("walk", None, 0.5, {"speed": walk_v()}, True), idle(1.0, 1.5)]
    elif kind == "turn":
        v = walk_v()
        sign = float(rng.choice([-1, 1]))
        items = [idle(0.8, 1.2), ("walk", None, 1.0, {"speed": v, "yaw_rate": sign * rng.uniform(25, 60)}, False),
                 ("walk", None, 1.0, {"speed": walk_v(), "yaw_rate": -sign * rng.uniform(25, 60)}, True),
                 ("walk", None, 1.0, {"speed": walk_v(), "yaw_rate": turn(5, 20)}, True), idle(1.0, 1.5)]
    elif kind == "idle":
        items = [("idle", None, 1.0, {}, False),
                 ("walk", None, 0.5, {"speed": float(rng.uniform(0.6, 1.0)), "yaw_rate": turn(0, 30)}, True),
                 ("idle", None, 1.0, {}, True)]
    elif kind == "jump":
        items = [idle(0.6, 1.2), jump()]
        total = sum(it[1] for it in items)
        while True:
            gap, nxt = idle(0.8, 1.6), jump(optional=True)
            if total + gap[1] + nxt[1] + 1.0 > seconds:
                break
            items += [gap, nxt]
            total += gap[1] + nxt[1]
        items.append(("idle", None, 1.0, {}, False))
    elif kind == "mixed":
        items = [idle(0.8, 1.2), ("walk", None, 1.0, {"speed": walk_v()}, False),
                 ("walk", None, 1.0, {"speed": walk_v(), "yaw_rate": turn(20, 45)}, True),
                 ("run", None, 1.0, {"speed": run_v()}, True),
                 ("walk", None, 0.6, {"speed": walk_v()}, True), idle(1.2, 1.6), jump(optional=True),
                 idle(1.0, 1.2)]
    else:
        raise ValueError(f"unknown synthetic sequence kind {kind!r}; known: {', '.join(KINDS)}")
    laid = _fit(items, seconds, min_flex=2.5 if kind != "jump" else 0.8)
    segs, t = [], 0.0
    for typ, dur, params in laid:
        seg = Segment(typ, t, t + dur, **params)
        if typ == "jump":
            seg.takeoff = t + 0.25 + 0.45 + 0.22
            seg.landing = seg.takeoff + seg.flight_time
        segs.append(seg)
        t += dur
    segs[-1].end = seconds
    return segs


# --------------------------------------------------------------------------------------------
# Sequence generation

def _noise(rng: np.random.Generator, t: np.ndarray, channels: int, fmin=0.05, fmax=0.35, terms=3) -> np.ndarray:
    """(T, channels) smooth random signals in [-1, 1]: sums of slow sinusoids."""
    f = rng.uniform(fmin, fmax, (channels, terms))
    ph = rng.uniform(0.0, 2 * np.pi, (channels, terms))
    amp = rng.uniform(0.3, 1.0, (channels, terms))
    amp /= amp.sum(1, keepdims=True)
    return np.einsum("ck,tck->tc", amp, np.sin(2 * np.pi * f[None] * t[:, None, None] + ph[None]))


def _jump_overlay(t: np.ndarray, seg: Segment, depth: float) -> dict[str, np.ndarray]:
    """Keyframed jump channels (deg) over the segment, piecewise linear then lightly smoothed."""
    t0 = seg.start + 0.25
    t1 = t0 + 0.45
    t2 = seg.takeoff
    tf = seg.flight_time
    keys = np.array([t0, t1, t2, t2 + 0.5 * tf, seg.landing, seg.landing + 0.25, seg.landing + 0.85])
    table = {  # standing, crouch, take-off, apex, landing, absorb, standing
        "root_pitch": (0, 25 * depth, 5, 8, 8, 20, 0),
        "hip": (0, 45 * depth, -5, 30, 20, 40, 0),
        "knee": (0, 105 * depth, 3, 50, 20, 75, 0),
        "foot": (0, 0, -35, -15, -5, 0, 0),
        "shoulder": (0, -45, 140, 120, 60, 10, 0),
        "elbow": (0, 25, 10, 15, 20, 25, 0),
        "spine": (0, 10 * depth, 0, 3, 5, 10, 0),
    }
    return {k: np.interp(t, keys, np.asarray(v, dtype=np.float64), left=0.0, right=0.0) for k, v in table.items()}


def _controls(segs: list[Segment], fps: float, n: int, rng: np.random.Generator, rest: np.ndarray,
              style: _Style, table: np.ndarray) -> _Controls:
    t = np.arange(n) / fps
    sig = lambda sec: sec * fps  # noqa: E731
    v_t, w_t, g_t, u_t = (np.zeros(n) for _ in range(4))
    for seg in segs:
        m = (t >= seg.start) & (t < seg.end)
        v_t[m] = seg.speed
        w_t[m] = seg.yaw_rate * _DEG
        g_t[m] = 1.0 if seg.type == "run" else 0.0
        u_t[m] = 1.0 if seg.type in ("idle", "jump") else 0.0
    v = np.maximum(gaussian_filter1d(v_t, sig(0.35), mode="nearest"), 0.0)
    g = np.clip(gaussian_filter1d(g_t, sig(0.25), mode="nearest"), 0.0, 1.0)
    u = np.clip(gaussian_filter1d(u_t, sig(0.3), mode="nearest"), 0.0, 1.0)
    u = np.where(u > 0.995, 1.0, np.where(u < 0.005, 0.0, u))
    omega = gaussian_filter1d(w_t, sig(0.4), mode="nearest") * np.clip(v / 0.6, 0.0, 1.0)
    heading = rng.uniform(0.0, 2 * np.pi) + np.cumsum(omega) / fps
    lean = -np.arctan(v * omega / GRAVITY)

    # leaning into a turn puts the feet outside the pelvis' circle; rotating about the pelvis then
    # costs omega * lateral offset of ground speed, which the legs make up by striding longer
    pelvis_h = float(rest[0, 1] - rest[(10, 11), 1].mean())
    amp, freq = _amplitude(v * (1.0 + pelvis_h * omega ** 2 / GRAVITY), g, table, style)
    phase = rng.uniform(0.0, 1.0) + np.cumsum(freq) / fps

    # weight shifts: random targets every 2-5 s, smoothed
    shift_t = np.zeros(n)
    k, cur = 0, 0.0
    while k < n:
        length = int(rng.uniform(2.0, 5.0) * fps)
        shift_t[k:k + length] = cur
        cur = float(rng.uniform(-0.9, 0.9))
        k += length
    shift = gaussian_filter1d(shift_t, sig(0.6), mode="nearest")

    jump = {ch: np.zeros(n) for ch in _JUMP_CHANNELS}
    airborne = np.zeros(n, bool)
    v_air = np.stack([v * np.sin(heading), v * np.cos(heading)], 1)       # running flight: requested speed
    quiet = np.zeros(n)
    for seg in segs:
        if seg.type != "jump":
            continue
        ov = _jump_overlay(t, seg, depth=float(rng.uniform(0.75, 1.0)))
        for ch in _JUMP_CHANNELS:
            jump[ch] = jump[ch] + ov[ch]
        fly = (t >= seg.takeoff) & (t < seg.landing)
        airborne |= fly
        vj = seg.jump_distance / seg.flight_time
        v_air[fly] = np.stack([vj * np.sin(heading[fly]), vj * np.cos(heading[fly])], 1)
        quiet[(t >= seg.start) & (t < seg.end)] = 1.0
    quiet = np.clip(gaussian_filter1d(quiet, sig(0.3), mode="nearest") * 1.5, 0.0, 1.0)
    shift = shift * (1.0 - quiet)

    return _Controls(p_left=phase % 1.0, p_right=(phase + 0.5) % 1.0, amp=amp, run=g, idle=u, heading=heading,
                     speed=v, lean_roll=lean, shift=shift, noise=_noise(rng, t, 10), jump=jump,
                     airborne=airborne, v_air=v_air,
                     turn_lead=omega * 0.5 * (S_WALK * (1.0 - g) + S_RUN * g) / np.maximum(freq, 1e-3))


def _rest(body: BodyModel, betas: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return body.rest_joints(torch.as_tensor(betas[:SHAPE_BETAS], dtype=torch.float32)).double().numpy()


def sample_betas(rng: np.random.Generator) -> np.ndarray:
    """(16,) subject shape: the first 10 ~ N(0, 0.7^2) clipped to +-2, the remaining 6 zero."""
    b = np.zeros(NUM_BETAS)
    b[:SHAPE_BETAS] = np.clip(rng.normal(0.0, BETA_STD, SHAPE_BETAS), -2.0, 2.0)
    return b


def generate_sequence(kind: str, seconds: float, fps: float, betas: np.ndarray, rng: np.random.Generator,
                      body: BodyModel | None = None, style_rng: np.random.Generator | None = None,
                      _cache: dict | None = None) -> SyntheticSequence:
    """One synthetic clip of ``kind`` (see ``KINDS``), ``seconds`` long at ``fps``, Y-up.

    ``rng`` drives the plan and the motion; ``style_rng`` (default: ``rng``) the subject's manner.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown synthetic sequence kind {kind!r}; known: {', '.join(KINDS)}")
    if not seconds >= MIN_SECONDS or not fps > 0:
        raise ValueError(f"a synthetic clip needs seconds >= {MIN_SECONDS:g} and fps > 0 (got {seconds}, {fps})")
    body = body if body is not None else MannequinBody()
    betas = np.asarray(betas, dtype=np.float64).reshape(-1)
    if betas.shape[0] < NUM_BETAS:
        betas = np.pad(betas, (0, NUM_BETAS - betas.shape[0]))
    style = _Style.sample(style_rng if style_rng is not None else rng)
    rest = _rest(body, betas)
    key = (betas.tobytes(), style)
    if _cache is not None and key in _cache:
        table = _cache[key]
    else:
        table = _calibrate(rest, style)
        if _cache is not None:
            _cache[key] = table
    n = max(2, int(round(seconds * fps)))
    segs = _plan(kind, n / fps, rng)
    ctrl = _controls(segs, fps, n, rng, rest, style, table)
    posed = _pose(ctrl, style, rest)
    start = rng.uniform(-0.5, 0.5, 2)
    transl = _translation(posed, fps, ctrl.v_air, start)
    posed = _hold_trailing(posed, transl, rest)
    # the re-posed trailing/swing leg must not dip below the floor: lift where needed (vertical only)
    transl[:, 1] += np.maximum(0.0, -(posed.soles[..., 1].min(axis=(1, 2)) + transl[:, 1]))
    aa = mat_to_aa(torch.from_numpy(posed.rotmats)).numpy()                # (T, 22, 3)
    return SyntheticSequence(kind=kind, fps=float(fps), betas=betas, transl=transl, root_orient=aa[:, 0],
                             body_pose=aa[:, 1:], segments=segs)


def amass_arrays(seq: SyntheticSequence, body: BodyModel | None = None) -> dict[str, np.ndarray]:
    """The AMASS SMPL-X N members of a clip (:func:`primal.data.amass.amass_members`)."""
    body = body if body is not None else MannequinBody()
    with torch.no_grad():
        pelvis = body.pelvis_rest(torch.as_tensor(seq.betas[:SHAPE_BETAS], dtype=torch.float32)).double().numpy()
    return amass_members(seq.root_orient, seq.transl, seq.body_pose, seq.betas, pelvis, seq.fps)


def _resolve_sizes(num_sequences_per_subset: dict[str, int] | int | str | SyntheticProfile,
                   seconds: float | tuple[float, float] | None) -> tuple[dict[str, int], tuple[float, float], int]:
    if isinstance(num_sequences_per_subset, (int, np.integer)) and not isinstance(num_sequences_per_subset, bool):
        num_sequences_per_subset = {s: int(num_sequences_per_subset) for s in TRAIN_SUBSETS + TEST_SUBSETS}
    if isinstance(num_sequences_per_subset, str):
        if num_sequences_per_subset not in PROFILES:
            raise ValueError(f"unknown synthetic profile {num_sequences_per_subset!r}; known: {', '.join(PROFILES)}")
        num_sequences_per_subset = PROFILES[num_sequences_per_subset]
    if isinstance(num_sequences_per_subset, SyntheticProfile):
        prof = num_sequences_per_subset
        sizes, secs, subjects = dict(prof.sequences), prof.seconds, prof.subjects
    else:
        sizes, secs, subjects = dict(num_sequences_per_subset), (20.0, 30.0), 4
    if seconds is not None:
        secs = (float(seconds), float(seconds)) if np.isscalar(seconds) else (float(seconds[0]), float(seconds[1]))
    if secs[0] < MIN_SECONDS or secs[1] < secs[0]:
        raise ValueError(f"seconds must be >= {MIN_SECONDS:g} and (min, max) ordered, got {secs}")
    for name, k in sizes.items():
        if int(k) < 0 or "/" in name or name in ("", ".", ".."):
            raise ValueError(f"bad subset entry {name!r}: {k}")
    return {k: int(v) for k, v in sizes.items()}, secs, max(1, int(subjects))


def generate_dataset(out_dir: str | Path,
                     num_sequences_per_subset: dict[str, int] | int | str | SyntheticProfile = "cpu",
                     seconds: float | tuple[float, float] | None = None, seed: int = 0,
                     fps: float | Sequence[float] = FRAME_RATES, kinds: Sequence[str] | None = None,
                     body: BodyModel | None = None, subjects: int | None = None, compress: bool = True) -> dict:
    """Write the synthetic AMASS-layout dataset under ``out_dir`` (replaced atomically); return the manifest.

    ``num_sequences_per_subset``: a profile name (``smoke``, ``cpu``), a ``SyntheticProfile``, a
    ``{subset: count}`` dict, or one count for each of ``TRAIN_SUBSETS + TEST_SUBSETS``. ``seconds``: per-sequence length, one value or a (min, max) range
    (default: the profile's). ``fps``: one rate, or rates dealt to the files in turn (default 30,
    60, 100, 120). ``kinds``: the sequence kinds dealt in turn (default all of ``KINDS``).
    ``subjects``: subjects per subset (default: the profile's). ``compress``: zip-deflate the npz
    members (about 5x smaller, since hands/jaw/eyes are zeros; ``np.load`` reads both).
    Sequence i of the whole dataset has kind ``kinds[i % len(kinds)]``; the same seed gives the same
    arrays.
    """
    sizes, secs, n_subjects = _resolve_sizes(num_sequences_per_subset, seconds)
    n_subjects = subjects if subjects is not None else n_subjects
    rates = [float(fps)] if np.isscalar(fps) else [float(r) for r in fps]
    kinds = tuple(kinds) if kinds is not None else KINDS
    for k in kinds:
        if k not in KINDS:
            raise ValueError(f"unknown synthetic sequence kind {k!r}; known: {', '.join(KINDS)}")
    body = body if body is not None else MannequinBody()
    t_start = time.perf_counter()
    files, cache, i_global = [], {}, 0
    out_dir = Path(out_dir)
    with atomic_path(out_dir) as tmp:
        tmp.mkdir()
        for s_idx, subset in enumerate(sizes):
            count = sizes[subset]
            subj_betas = [sample_betas(np.random.default_rng(np.random.SeedSequence([seed, s_idx, 1_000_000 + k])))
                          for k in range(min(n_subjects, max(count, 1)))]
            for i in range(count):
                kind = kinds[i_global % len(kinds)]
                rate = rates[i_global % len(rates)]
                subj = i % len(subj_betas)
                rng = np.random.default_rng(np.random.SeedSequence([seed, s_idx, i]))
                length = float(rng.uniform(*secs)) if secs[1] > secs[0] else secs[0]
                style_rng = np.random.default_rng(np.random.SeedSequence([seed, s_idx, 1_000_000 + subj, 7]))
                seq = generate_sequence(kind, length, rate, subj_betas[subj], rng, body=body,
                                        style_rng=style_rng, _cache=cache)
                subject = f"subject_{subj + 1:02d}"
                rel = Path(subset) / subject / f"{kind}_{i:02d}_stageii.npz"
                (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
                (np.savez_compressed if compress else np.savez)(tmp / rel, **amass_arrays(seq, body))
                files.append({
                    "path": rel.as_posix(), "subset": subset, "subject": subject, "kind": kind,
                    "fps": rate, "frames": seq.num_frames, "seconds": seq.num_frames / rate,
                    "betas": [round(float(b), 6) for b in seq.betas],
                    "split": "test" if subset in TEST_SUBSETS else "train",
                    "segments": [asdict(sg) for sg in seq.segments],
                })
                i_global += 1
        manifest = {
            "generator": "primal.data.synthetic", "synthetic": True,
            "note": "procedural motions so the pipeline runs anywhere; real results need AMASS",
            "seed": int(seed), "subsets": sizes, "train_subsets": [s for s in sizes if s not in TEST_SUBSETS],
            "test_subsets": [s for s in sizes if s in TEST_SUBSETS], "seconds": list(secs),
            "frame_rates": rates, "kinds": list(kinds), "num_files": len(files),
            "total_seconds": float(sum(f["seconds"] for f in files)),
            "files": files,
        }
        (tmp / MANIFEST_NAME).write_text(json.dumps(manifest, indent=1) + "\n")
    manifest["generation_seconds"] = time.perf_counter() - t_start  # not in the file: keep it deterministic
    return manifest
