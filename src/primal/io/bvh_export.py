"""Export a ``Motion`` as BVH with the SMPL-X body skeleton (22 joints, Mixamo joint names).

The hierarchy is SMPL-X's (``primal.body.skeleton.PARENTS``) with the rest offsets of the
motion's own body shape (the body model's rest joints for its betas), in metres, Y-up, the body
facing +z with its left on +x (the SMPL-X rest frame, which :mod:`primal.data.bvh` assumes).
Joint names are the Mixamo names that :data:`primal.data.bvh.SKELETONS` maps onto SMPL-X, so
the project's own reader retargets the file back onto the same joints. Channels: the root has
``Xposition Yposition Zposition Zrotation Yrotation Xrotation`` (the pelvis position in the world,
its OFFSET is zero), the others ``Zrotation Yrotation Xrotation`` (R = Rz Ry Rx, degrees, local).
End Sites extend the leaves (toes, head, hands) along their last bone.

The reader has no body shape (it returns zero betas and scales the skeleton to the neutral leg
length), so a file read back reproduces the joints exactly for zero betas; for other shapes it
gives the neutral body doing the same motion.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from primal.body.rotations import aa_to_mat
from primal.body.skeleton import NUM_JOINTS, PARENTS
from primal.data.bvh import SKELETONS
from primal.data.readers import Motion
from primal.io_utils import atomic_path

JOINT_NAMES = SKELETONS["mixamo"]  # SMPL-X joint order
ROOT_CHANNELS = "Xposition Yposition Zposition Zrotation Yrotation Xrotation"
JOINT_CHANNELS = "Zrotation Yrotation Xrotation"
END_SITE_LENGTH = {10: 0.05, 11: 0.05, 15: 0.12, 20: 0.08, 21: 0.08}  # leaf joint -> metres


def euler_zyx_degrees(rot: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 3) angles (z, y, x) in degrees with R = Rz Ry Rx."""
    r = np.asarray(rot, np.float64)
    cy = np.hypot(r[..., 0, 0], r[..., 1, 0])
    y = np.arctan2(-r[..., 2, 0], cy)  # accurate near +-90 degrees, where arcsin is not
    gimbal = cy < 1e-9
    z = np.where(gimbal, np.arctan2(-r[..., 0, 1], r[..., 1, 1]), np.arctan2(r[..., 1, 0], r[..., 0, 0]))
    x = np.where(gimbal, 0.0, np.arctan2(r[..., 2, 1], r[..., 2, 2]))
    return np.degrees(np.stack([z, y, x], -1))


def rest_joints_of(motion: Motion, body: Any) -> np.ndarray:
    """(22, 3) rest joints of the motion's body shape (the body model's first betas)."""
    k = getattr(body, "num_betas", 10)
    b = np.zeros(k, np.float32)
    src = np.asarray(motion.betas, np.float32).reshape(-1)[:k]
    b[: src.size] = src
    with torch.no_grad():
        return body.rest_joints(torch.from_numpy(b)).double().numpy()


def bvh_text(motion: Motion, body: Any) -> str:
    """The BVH file of ``motion`` as text (see the module docstring)."""
    rest = rest_joints_of(motion, body)
    children = {j: [c for c in range(NUM_JOINTS) if PARENTS[c] == j] for j in range(NUM_JOINTS)}
    lines = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        p = PARENTS[j]
        offset = np.zeros(3) if p < 0 else rest[j] - rest[p]
        lines.append(f"{ind}{'ROOT' if p < 0 else 'JOINT'} {JOINT_NAMES[j]}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}\tOFFSET {offset[0]:.6f} {offset[1]:.6f} {offset[2]:.6f}")
        chans = ROOT_CHANNELS if p < 0 else JOINT_CHANNELS
        lines.append(f"{ind}\tCHANNELS {len(chans.split())} {chans}")
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j]:
            bone = rest[j] - rest[p]
            end = bone / np.linalg.norm(bone) * END_SITE_LENGTH.get(j, 0.05)
            lines.extend([f"{ind}\tEnd Site", f"{ind}\t{{", f"{ind}\t\tOFFSET {end[0]:.6f} {end[1]:.6f} {end[2]:.6f}",
                          f"{ind}\t}}"])
        lines.append(f"{ind}}}")

    emit(0, 0)
    order = []  # joints in the order their blocks (and so their channels) appear

    def walk(j: int) -> None:
        order.append(j)
        for c in children[j]:
            walk(c)

    walk(0)
    aa = np.concatenate([motion.root_orient[:, None], motion.body_pose], 1).astype(np.float64)  # (T, 22, 3)
    euler = euler_zyx_degrees(aa_to_mat(torch.from_numpy(aa)).numpy())[:, order]               # (T, 22, 3)
    pelvis = np.asarray(motion.transl, np.float64) + rest[0]                                   # world pelvis
    values = np.concatenate([pelvis, euler.reshape(len(aa), -1)], 1)
    lines += ["MOTION", f"Frames: {len(values)}", f"Frame Time: {1.0 / motion.fps:.10f}"]
    lines += [" ".join(f"{v:.6f}" for v in row) for row in values]
    return "\n".join(lines) + "\n"


def write_bvh(path: str | Path, motion: Motion, body: Any) -> Path:
    """Write ``motion`` as BVH at ``path`` (atomically); ``body``: the body model of its betas."""
    text = bvh_text(motion, body)
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path
