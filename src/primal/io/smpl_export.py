"""Export a ``Motion`` as a Meshcapade ``.smpl`` file (SMPL-X, Y-up; read by :mod:`primal.data.readers`).

A compressed npz with the Meshcapade members: ``smplVersion`` 2 (SMPL-X), ``gender`` (int enum:
0 neutral, 1 male, 2 female), ``shapeParameters`` (the betas), ``frameCount``, ``frameRate``,
``bodyTranslation`` (T, 3), ``bodyPose`` (T, 22, 3) (root then the 21 body joints, axis-angle),
and the face and hands at rest (``headPose`` (T, 3, 3), ``left/rightHandPose`` (T, 15, 3)).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from primal.data.readers import GENDERS, Motion
from primal.io_utils import atomic_path


def smpl_arrays(motion: Motion) -> dict[str, np.ndarray]:
    """The ``.smpl`` members of ``motion`` (float32 / int32 like Meshcapade's files)."""
    t = motion.num_frames
    pose = np.concatenate([motion.root_orient[:, None], motion.body_pose], 1).astype(np.float32)
    out = {
        "smplVersion": np.array(2, np.int32),
        "gender": np.array(GENDERS.index(motion.gender) if motion.gender in GENDERS else 0, np.int32),
        "shapeParameters": np.asarray(motion.betas, np.float32).reshape(-1),
        "frameCount": np.array(t, np.int32),
        "frameRate": np.array(motion.fps, np.float32),
        "bodyTranslation": np.asarray(motion.transl, np.float32),
        "bodyPose": pose,
        "headPose": np.zeros((t, 3, 3), np.float32),
        "leftHandPose": np.zeros((t, 15, 3), np.float32),
        "rightHandPose": np.zeros((t, 15, 3), np.float32),
    }
    for k, a in out.items():
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise ValueError(f"refusing to export non-finite values in {k!r}")
    return out


def write_smpl(path: str | Path, motion: Motion) -> Path:
    """Write ``motion`` as ``.smpl`` at ``path`` (atomically, the name kept as given)."""
    arrays = smpl_arrays(motion)
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:  # a file object: np.savez would append .npz to the name
            np.savez_compressed(f, **arrays)
    return path
