"""BVH motion files: parse, check, and retarget onto the SMPL-X body (22 joints) as a ``Motion``.

Parsing follows the BVH grammar (HIERARCHY: ROOT / JOINT / End Site blocks with OFFSET and
CHANNELS; MOTION: ``Frames:``, ``Frame Time:``, one line of channel values per frame). Rotation
channels are Euler angles in degrees composed in the order they are listed (``Zrotation
Yrotation Xrotation`` -> R = Rz Ry Rx); a joint's rotation is relative to its parent, and its
children's OFFSETs are rotated by its global rotation.

Retargeting (skeletons with CMU, Mixamo, 100STYLE or LAFAN1 joint names, or any skeleton with a user
map, :func:`read_joint_map`; Y-up, resting with the body facing +z and its left on +x, like SMPL-X's
rest pose):

- every SMPL-X joint j is paired with the BVH joint whose global rotation moves the same body
  segment (``SKELETONS`` or the user map; intermediate BVH joints such as CMU's ``LHipJoint`` or
  100STYLE's ``Chest3`` fold into the globals of their descendants);
- global rotations transfer as R_j(t) = G_j(t) A_j, where A_j is the smallest rotation taking
  SMPL-X's rest bone j -> child onto the BVH's rest bone (so the BVH rest stance, e.g. CMU's splayed
  legs, is reproduced, not added); leaf joints (feet, head, wrists) get A_j = I;
- local rotations are R_parent^T R_j; translation = BVH hips position x scale - P(beta), with
  scale (metres per BVH unit) from the leg length (SMPL-X hip -> ankle over the BVH's), unless given.

A leading bind frame (many exports start with the rest or T-pose and cut to the take: some joint
turns more than ``BIND_JUMP_DEG`` and ``BIND_JUMP_RATIO`` times the clip's median per-frame turn
between frames 0 and 1) is dropped, with a note.

Betas are zero (a BVH has no body shape); the notes of the ``Motion`` say how it was retargeted.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from primal.body.rotations import mat_to_aa
from primal.body.skeleton import JOINT_NAMES, NUM_BETAS, PARENTS
from primal.data.clip import Motion
from primal.data.errors import MotionFileError

FPS_RANGE = (1.0, 1000.0)
AXES = {"X": 0, "Y": 1, "Z": 2}
MIXAMO = ("Hips", "LeftUpLeg", "RightUpLeg", "Spine", "LeftLeg", "RightLeg", "Spine1", "LeftFoot", "RightFoot",
          "Spine2", "LeftToeBase", "RightToeBase", "Neck", "LeftShoulder", "RightShoulder", "Head", "LeftArm",
          "RightArm", "LeftForeArm", "RightForeArm", "LeftHand", "RightHand")
# SMPL-X joint (index) -> BVH joint name, per naming convention; checked in this order
SKELETONS: dict[str, tuple[str, ...]] = {
    "cmu": ("Hips", "LeftUpLeg", "RightUpLeg", "LowerBack", "LeftLeg", "RightLeg", "Spine", "LeftFoot", "RightFoot",
            "Spine1", "LeftToeBase", "RightToeBase", "Neck1", "LeftShoulder", "RightShoulder", "Head", "LeftArm",
            "RightArm", "LeftForeArm", "RightForeArm", "LeftHand", "RightHand"),
    "mixamo": MIXAMO,
    "100style": ("Hips", "LeftHip", "RightHip", "Chest", "LeftKnee", "RightKnee", "Chest2", "LeftAnkle", "RightAnkle",
                 "Chest4", "LeftToe", "RightToe", "Neck", "LeftCollar", "RightCollar", "Head", "LeftShoulder",
                 "RightShoulder", "LeftElbow", "RightElbow", "LeftWrist", "RightWrist"),
    # LAFAN1: Mixamo names without a namespace, but LeftToe / RightToe for LeftToeBase / RightToeBase
    "lafan1": tuple(n.replace("ToeBase", "Toe") for n in MIXAMO),
}
# the child whose rest bone aligns each SMPL-X joint (None: leaf or root, A = I)
BONE_CHILD = (None, 4, 5, 6, 7, 8, 9, 10, 11, 12, None, None, 15, 16, 17, None, 18, 19, 20, 21, None, None)
LEG = (1, 4, 7)  # left hip -> knee -> ankle: the scale reference


@dataclass
class BvhClip:
    """A parsed BVH file: joints in file order (parents before children)."""

    names: list[str]
    parents: list[int]
    offsets: np.ndarray         # (J, 3) rest offsets from the parent, BVH units
    channels: list[list[str]]   # per joint, e.g. ["Xposition", ..., "Zrotation", ...]
    frame_time: float
    motion: np.ndarray          # (T, C) channel values in file order

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def global_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Global rotations (T, J, 3, 3) and joint positions (T, J, 3), BVH units."""
        t, j = self.motion.shape[0], len(self.names)
        rot, pos = np.zeros((t, j, 3, 3)), np.zeros((t, j, 3))
        col = 0
        for k, (chans, parent) in enumerate(zip(self.channels, self.parents)):
            local, trans = np.broadcast_to(np.eye(3), (t, 3, 3)), np.broadcast_to(self.offsets[k], (t, 3)).copy()
            if parent >= 0 and any(c.endswith("position") for c in chans):
                trans[:] = 0.0  # a non-root joint's position channels replace its offset; the root's add to it
            for name in chans:
                v = self.motion[:, col]
                col += 1
                axis = AXES[name[0]]
                if name.endswith("position"):
                    trans[:, axis] += v
                else:
                    local = local @ _axis_rotation(axis, np.deg2rad(v))
            if parent < 0:
                rot[:, k], pos[:, k] = local, trans
            else:
                rot[:, k] = rot[:, parent] @ local
                pos[:, k] = pos[:, parent] + np.einsum("tij,tj->ti", rot[:, parent], trans)
        return rot, pos


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking direction ``a`` onto direction ``b`` (Rodrigues)."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    v, c = np.cross(a, b), float(np.dot(a, b))
    if c < -1 + 1e-9:  # opposite: half a turn about any axis normal to a
        n = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        n /= np.linalg.norm(n)
        return 2 * np.outer(n, n) - np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


def _axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    m = np.zeros(angle.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m[..., axis, axis] = 1.0
    m[..., i, i], m[..., j, j] = c, c
    m[..., i, j], m[..., j, i] = -s, s
    return m


def parse_bvh(path: str | Path) -> BvhClip:
    """Read and check a BVH file; raises ``MotionFileError`` naming the file and the problem."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise MotionFileError(path, "no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise MotionFileError(path, f"cannot read as text ({e})") from None
    head, sep, body = text.partition("MOTION")
    if not sep:
        raise MotionFileError(path, "no MOTION section (not a BVH file, or truncated)")
    tokens = head.split()
    if not tokens or tokens[0] != "HIERARCHY":
        raise MotionFileError(path, "does not start with HIERARCHY (not a BVH file)")
    names, parents, offsets, channels = [], [], [], []
    stack: list[int] = []
    pending: int | None = None  # joint whose block was opened by its name, waiting for "{"
    end_site = 0  # depth of End Site blocks open
    i = 1

    def need(n: int, what: str) -> list[str]:
        if i + n > len(tokens):
            raise MotionFileError(path, f"hierarchy truncated in {what}")
        return tokens[i:i + n]

    try:
        while i < len(tokens):
            tok = tokens[i]
            if tok in ("ROOT", "JOINT"):
                (name,) = need(2, tok)[1:]
                if (tok == "ROOT") != (not stack) or end_site:
                    raise MotionFileError(path, f"{tok} {name} in the wrong place")
                names.append(name)
                parents.append(stack[-1] if stack else -1)
                offsets.append(None)
                channels.append([])
                pending = len(names) - 1
                i += 2
            elif tok == "End":
                if need(2, "End Site")[1] != "Site" or not stack:
                    raise MotionFileError(path, "malformed End Site")
                end_site += 1
                pending = -1
                i += 2
            elif tok == "{":
                if pending is None:
                    raise MotionFileError(path, "unexpected '{'")
                if pending >= 0:
                    stack.append(pending)
                pending = None
                i += 1
            elif tok == "}":
                if end_site:
                    end_site -= 1
                elif stack:
                    stack.pop()
                else:
                    raise MotionFileError(path, "unbalanced '}'")
                i += 1
            elif tok == "OFFSET":
                vals = [float(v) for v in need(4, "OFFSET")[1:]]
                if not end_site:
                    offsets[stack[-1]] = vals
                i += 4
            elif tok == "CHANNELS":
                n = int(need(2, "CHANNELS")[1])
                chans = need(2 + n, "CHANNELS")[2:]
                bad = [c for c in chans if len(c) != 9 or c[0] not in AXES or c[1:] not in ("position", "rotation")]
                if bad or end_site or not stack:
                    raise MotionFileError(path, f"bad CHANNELS {' '.join(chans)}")
                channels[stack[-1]] = chans
                i += 2 + n
            else:
                raise MotionFileError(path, f"unexpected token {tok!r} in the hierarchy")
    except (ValueError, IndexError) as e:
        if isinstance(e, MotionFileError):
            raise
        raise MotionFileError(path, f"malformed hierarchy near token {i} ({e})") from None
    if stack or end_site or not names:
        raise MotionFileError(path, "hierarchy has unclosed blocks or no joints")
    if any(o is None for o in offsets):
        raise MotionFileError(path, f"joint {names[[o is None for o in offsets].index(True)]} has no OFFSET")

    lines = [ln.strip() for ln in body.strip().splitlines() if ln.strip()]
    if len(lines) < 2 or not lines[0].startswith("Frames:") or not lines[1].startswith("Frame Time:"):
        raise MotionFileError(path, "MOTION section lacks 'Frames:' and 'Frame Time:'")
    try:
        frames, frame_time = int(lines[0].split(":")[1]), float(lines[1].split(":")[1])
    except ValueError as e:
        raise MotionFileError(path, f"bad frame count or frame time ({e})") from None
    if not (np.isfinite(frame_time) and FPS_RANGE[0] <= 1.0 / max(frame_time, 1e-12) <= FPS_RANGE[1]):
        raise MotionFileError(path, f"frame time {frame_time} s is not a usable rate")
    rows = lines[2:]
    if len(rows) != frames:
        raise MotionFileError(path, f"'Frames: {frames}' but {len(rows)} frame lines (truncated?)")
    width = sum(len(c) for c in channels)
    try:
        motion = np.array([[float(v) for v in r.split()] for r in rows], dtype=np.float64)
    except ValueError as e:
        raise MotionFileError(path, f"non-numeric frame values ({e})") from None
    if frames < 1 or motion.ndim != 2 or motion.shape[1] != width:
        counts = sorted({len(r.split()) for r in rows})
        raise MotionFileError(path, f"frames must have {width} channel values, found {counts}")
    if not np.isfinite(motion).all():
        raise MotionFileError(path, "non-finite channel values")
    return BvhClip(names, parents, np.array(offsets, dtype=np.float64), channels, frame_time, motion)


def read_joint_map(path: str | Path) -> tuple[str, ...]:
    """A user's joint map, a YAML mapping ``BVH joint name: SMPL-X body joint name`` (``pelvis``,
    ``left_hip``, ... ``right_wrist``: :data:`primal.body.skeleton.JOINT_NAMES`) that names every one of
    the 22 body joints once -> the BVH name per SMPL-X joint, like a ``SKELETONS`` entry.
    Raises ``MotionFileError`` naming the map file and what is wrong with it."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MotionFileError(path, "no such joint map") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise MotionFileError(path, f"not a readable YAML joint map ({' '.join(str(e).split())})") from None
    if not isinstance(data, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in data.items()):
        raise MotionFileError(path, "a joint map is a YAML mapping of BVH joint name: SMPL-X joint name")
    unknown = sorted(set(data.values()) - set(JOINT_NAMES))
    if unknown:
        raise MotionFileError(path, f"not SMPL-X body joints: {', '.join(unknown)} (known: {', '.join(JOINT_NAMES)})")
    by_joint: dict[str, list[str]] = {}
    for bvh_name, joint in data.items():
        by_joint.setdefault(joint, []).append(bvh_name)
    twice = [f"{j} ({', '.join(n)})" for j, n in by_joint.items() if len(n) > 1]
    if twice:
        raise MotionFileError(path, f"SMPL-X joints mapped more than once: {'; '.join(twice)}")
    missing = [j for j in JOINT_NAMES if j not in by_joint]
    if missing:
        raise MotionFileError(path, f"the map leaves out SMPL-X joints: {', '.join(missing)}")
    return tuple(by_joint[j][0] for j in JOINT_NAMES)


def skeleton_map(clip: BvhClip, path: str | Path, joint_map: Sequence[str] | None = None) -> tuple[str, list[int]]:
    """(convention, BVH joint index per SMPL-X joint): the first of ``joint_map`` (the BVH name per
    SMPL-X joint, :func:`read_joint_map`) and ``SKELETONS`` whose names the file has, so that one map
    serves a folder that mixes its skeleton with built-in ones; namespaces such as ``mixamorig:`` are
    ignored."""
    bare = [n.split(":")[-1] for n in clip.names]
    maps = {"user-mapped": tuple(joint_map)} if joint_map is not None else {}
    for kind, wanted in {**maps, **SKELETONS}.items():
        if all(w in bare for w in wanted):
            return kind, [bare.index(w) for w in wanted]
    lacks = f"; the joint map's names it lacks: {', '.join(w for w in joint_map if w not in bare)}" if maps else ""
    raise MotionFileError(path, f"unknown skeleton: its joint names ({', '.join(bare)}) match none of "
                                f"{', '.join(SKELETONS)}{lacks}; map them onto the SMPL-X joints it needs "
                                f"({', '.join(JOINT_NAMES)}) in a YAML file of 'BVH name: SMPL-X joint' lines "
                                "and pass bvh.joint_map=that.yaml (primal export and render: --joint-map)")


BIND_JUMP_DEG = 30.0    # a leading frame is a bind pose when its step to frame 1 turns some joint this far
BIND_JUMP_RATIO = 10.0  # ... and that many times the clip's median per-frame turn


def leading_bind_frame(g_rot: np.ndarray) -> float | None:
    """The largest joint turn (deg) from frame 0 to frame 1 when frame 0 is a bind pose that the motion
    jumps away from (many BVH exports start with the rest or T-pose, then cut to the take), else None.

    ``g_rot``: global rotations (T, J, 3, 3) of the mapped joints at the file's rate."""
    if g_rot.shape[0] < 3:
        return None
    rel = np.swapaxes(g_rot[:-1], -1, -2) @ g_rot[1:]                 # (T-1, J, 3, 3)
    cos = np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    turn = np.degrees(np.arccos(cos)).max(-1)                          # (T-1,) largest joint turn per step
    first, rest = float(turn[0]), float(np.median(turn[1:]))
    return first if first > BIND_JUMP_DEG and first > BIND_JUMP_RATIO * rest else None


def read_bvh(path: str | Path, body: Any, scale: float | None = None, joint_map: Sequence[str] | None = None) -> Motion:
    """BVH file -> Y-up SMPL-X ``Motion`` at the file's rate (module docstring for the retargeting).

    ``body``: a ``BodyModel`` (its rest joints at zero betas give the bone directions and the leg
    length); ``scale``: metres per BVH unit (None: from the leg length); ``joint_map``: the BVH joint
    name per SMPL-X joint (:func:`read_joint_map`; None: the built-in ``SKELETONS``)."""
    import torch

    if not hasattr(body, "rest_joints"):
        raise TypeError("read_bvh needs a BodyModel (rest_joints) to retarget onto")
    clip = parse_bvh(path)
    kind, idx = skeleton_map(clip, path, joint_map)
    betas = np.zeros(NUM_BETAS)
    with torch.no_grad():
        rest = body.rest_joints(torch.zeros(1, getattr(body, "num_betas", 10)))[0].double().numpy()  # (22, 3)
    g_rot, g_pos = clip.global_transforms()                          # (T, J, 3, 3), (T, J, 3)
    zero = BvhClip(clip.names, clip.parents, clip.offsets, clip.channels, clip.frame_time,
                   np.zeros((1, clip.motion.shape[1])))
    _, rest_bvh = zero.global_transforms()                           # (1, J, 3) rest positions
    rest_bvh = rest_bvh[0]
    inferred = scale is None
    if inferred:
        bvh_leg = sum(np.linalg.norm(rest_bvh[idx[b]] - rest_bvh[idx[a]]) for a, b in zip(LEG, LEG[1:]))
        smpl_leg = sum(np.linalg.norm(rest[b] - rest[a]) for a, b in zip(LEG, LEG[1:]))
        if bvh_leg < 1e-9:
            raise MotionFileError(path, "the rest skeleton has zero leg length (cannot infer its unit)")
        scale = smpl_leg / bvh_leg
    align = np.broadcast_to(np.eye(3), (22, 3, 3)).copy()
    for j, c in enumerate(BONE_CHILD):
        if c is not None:
            align[j] = rotation_between(rest[c] - rest[j], rest_bvh[idx[c]] - rest_bvh[idx[j]])
    notes = []
    jump = leading_bind_frame(g_rot[:, idx])
    if jump is not None:
        g_rot, g_pos = g_rot[1:], g_pos[1:]
        notes.append(f"dropped frame 0: a bind pose the take jumps away from ({jump:.0f} deg in one frame)")
    glob = g_rot[:, idx] @ align                                      # (T, 22, 3, 3) SMPL-X globals
    parents = np.array(PARENTS[1:])
    local = np.swapaxes(glob[:, parents], -1, -2) @ glob[:, 1:]       # (T, 21, 3, 3)
    aa = mat_to_aa(torch.from_numpy(np.concatenate([glob[:, :1], local], 1))).numpy()  # (T, 22, 3)
    transl = g_pos[:, idx[0]] * scale - rest[0]
    fps = clip.fps
    notes.insert(0, f"retargeted from BVH ({kind} joint names) onto SMPL-X: global rotations with rest-bone "
                    f"alignment, {scale:.4g} m per BVH unit{' (from the leg length)' if inferred else ''}, "
                    "zero betas")
    return Motion(transl.astype(np.float32), aa[:, 0].astype(np.float32), aa[:, 1:].astype(np.float32),
                  betas.astype(np.float32), fps=fps, gender="neutral", model_type="smplx", source=str(path),
                  source_fps=fps, notes=notes)
