"""BVH files the tests write: the SMPL-X body's own rest skeleton under the joint names of a
convention (CMU, Mixamo, 100STYLE, LAFAN1 or a custom one that needs a user map), so that the true
joint positions of every frame are known (not a fixture file: import what you need)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import yaml

from primal.body.skeleton import JOINT_NAMES, PARENTS
from primal.data.bvh import SKELETONS

CUSTOM = tuple(f"b_{n.title().replace('_', '')}" for n in JOINT_NAMES)  # b_Pelvis, b_LeftHip, ...
NAMES = {**SKELETONS, "custom": CUSTOM}
# a fixed intermediate joint splitting the bone into an SMPL-X joint, as 100STYLE's Chest3 splits
# Chest2 -> Chest4 (its rotation channels stay zero, so the true joint positions do not change)
INSERTED = {"100style": {9: "Chest3"}}


def bvh_text(offsets: np.ndarray, root_pos: np.ndarray, euler_zyx_deg: np.ndarray, frame_time: float = 1 / 60,
             names: tuple[str, ...] = SKELETONS["cmu"], inserted: dict[int, str] | None = None) -> str:
    """A BVH of the 22-joint SMPL-X tree: joint k is named ``names[k]`` with parent PARENTS[k]
    (``inserted[k]``: a still joint halfway along k's incoming bone), the root 6 channels (XYZ
    position, ZYX rotation), the others ZYX; one End Site per leaf."""
    inserted = inserted or {}
    children = {j: [k for k in range(22) if PARENTS[k] == j] for j in range(22)}
    order: list[int | str] = []  # file order of the channel blocks: joint index, or an inserted joint's name

    def block(j: int, depth: int, offset: np.ndarray) -> list[str]:
        pad = "\t" * depth
        if j in inserted:
            order.append(inserted[j])
            inner = block_of(j, depth + 1, offset / 2)
            return [f"{pad}JOINT {inserted[j]}", pad + "{", f"{pad}\tOFFSET {fmt(offset / 2)}",
                    f"{pad}\tCHANNELS 3 Zrotation Yrotation Xrotation", *inner, pad + "}"]
        return block_of(j, depth, offset)

    def block_of(j: int, depth: int, offset: np.ndarray) -> list[str]:
        pad = "\t" * depth
        order.append(j)
        head = f"{pad}ROOT {names[j]}" if j == 0 else f"{pad}JOINT {names[j]}"
        chans = "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation" if j == 0 \
            else "CHANNELS 3 Zrotation Yrotation Xrotation"
        out = [head, pad + "{", f"{pad}\tOFFSET {fmt(offset)}", f"{pad}\t{chans}"]
        for c in children[j]:
            out += block(c, depth + 1, offsets[c])
        if not children[j]:
            out += [f"{pad}\tEnd Site", pad + "\t{", f"{pad}\t\tOFFSET 0.0 5.0 0.0", pad + "\t}"]
        return out + [pad + "}"]

    hierarchy = block(0, 0, offsets[0])
    rows = []
    for t in range(root_pos.shape[0]):
        vals = list(root_pos[t])
        for k in order:
            vals += [0.0, 0.0, 0.0] if isinstance(k, str) else list(euler_zyx_deg[t, k])
        rows.append(fmt(np.array(vals)))
    return "\n".join(["HIERARCHY", *hierarchy, "MOTION", f"Frames: {len(rows)}", f"Frame Time: {frame_time:.7f}",
                      *rows]) + "\n"


def fmt(v: np.ndarray) -> str:
    return " ".join(f"{x:.6f}" for x in v)


def rest_skeleton(body) -> tuple[np.ndarray, np.ndarray]:
    """(rest joints (22, 3) in metres, BVH offsets (22, 3) in metres) of ``body`` at zero betas."""
    with torch.no_grad():
        rest = body.rest_joints(torch.zeros(1, 10))[0].double().numpy()
    offsets = np.zeros((22, 3))
    offsets[1:] = rest[1:] - rest[list(PARENTS[1:])]
    return rest, offsets


def walk_cycle(rest: np.ndarray, seconds: float = 2.0, fps: float = 60.0) -> tuple[np.ndarray, np.ndarray]:
    """(root positions (T, 3) in metres, ZYX Euler angles (T, 22, 3) in degrees) of a 1 Hz walk at
    1.2 m/s along +z: legs and arms swing in opposition, knees bend in swing, the pelvis bobs and
    the spine counter-rotates."""
    t = np.arange(int(seconds * fps)) / fps
    s, c = np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)
    euler = np.zeros((len(t), 22, 3))
    euler[:, 1, 2], euler[:, 2, 2] = 25 * s, -25 * s                          # hips flex (X)
    euler[:, 4, 2], euler[:, 5, 2] = 30 * np.maximum(0, -s), 30 * np.maximum(0, s)  # knees bend in swing
    euler[:, 7, 2], euler[:, 8, 2] = 10 * c, -10 * c                          # ankles
    euler[:, 16, 2], euler[:, 17, 2] = -20 * s, 20 * s                        # arms swing against the legs
    euler[:, 16, 0], euler[:, 17, 0] = -60, 60                                # arms down from the rest pose
    euler[:, 18, 2], euler[:, 19, 2] = -15 + 5 * s, -15 - 5 * s              # elbows
    euler[:, 0, 1], euler[:, 9, 1] = 5 * s, -5 * s                            # pelvis / chest counter-rotate (Y)
    root = np.stack([0.02 * s, rest[0, 1] + 0.02 * np.cos(4 * np.pi * t), 1.2 * t], 1)
    return root, euler


def rest_pose(rest: np.ndarray, frames: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """(root positions, Euler angles) of the rest pose held still for ``frames`` frames."""
    return np.tile(rest[0], (frames, 1)), np.zeros((frames, 22, 3))


def write_bvh(path: Path, body, skeleton: str, root: np.ndarray, euler: np.ndarray, unit: float = 100.0) -> Path:
    """``path``: ``body``'s rest skeleton named as ``skeleton`` (a ``NAMES`` key), ``unit`` BVH units
    per metre, posed by ``root`` (metres) and ``euler``."""
    _, offsets = rest_skeleton(body)
    path.write_text(bvh_text(offsets * unit, root * unit, euler, names=NAMES[skeleton],
                             inserted=INSERTED.get(skeleton)))
    return path


def write_custom_map(path: Path) -> Path:
    """The user map of the ``custom`` skeleton: BVH joint name -> SMPL-X joint name."""
    path.write_text(yaml.safe_dump(dict(zip(CUSTOM, JOINT_NAMES)), sort_keys=False))
    return path


def true_joints(body, root: np.ndarray, euler: np.ndarray) -> np.ndarray:
    """The SMPL-X joints (T, 22, 3) that a file of ``write_bvh(root, euler)`` poses."""
    from scipy.spatial.transform import Rotation

    rest, _ = rest_skeleton(body)
    t = root.shape[0]
    rotmats = Rotation.from_euler("ZYX", euler.reshape(-1, 3), degrees=True).as_matrix().reshape(t, 22, 3, 3)
    with torch.no_grad():
        return body.joints_from_rotmats(torch.zeros(t, 10), torch.from_numpy(root - rest[0]),
                                        torch.from_numpy(rotmats)).numpy()
