"""Up-axis conversion between raw AMASS (Z-up) and the project's Y-up world (docs/data.md).

The point map is (x, y, z) -> (x, z, -y), i.e. the rotation ``ZUP_TO_YUP`` below. It is applied
to the root orientation (left-multiplied) and to the translation pelvis-aware, because the root
rotates about the pelvis P(beta): transl' = R (transl + P) - P. The body pose is unchanged.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

ZUP_TO_YUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def rotate_root(root_orient: np.ndarray, transl: np.ndarray, pelvis_rest: np.ndarray,
                rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Apply a global rotation to a motion: axis-angle root (T, 3), transl (T, 3), P(beta) (3,)."""
    r_root = Rotation.from_matrix(rot) * Rotation.from_rotvec(root_orient)
    new_transl = (transl + pelvis_rest) @ rot.T - pelvis_rest
    return r_root.as_rotvec(), new_transl


def zup_to_yup(root_orient: np.ndarray, transl: np.ndarray, pelvis_rest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Raw AMASS (Z-up) -> Y-up world."""
    return rotate_root(root_orient, transl, pelvis_rest, ZUP_TO_YUP)


def yup_to_zup(root_orient: np.ndarray, transl: np.ndarray, pelvis_rest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Y-up world -> raw AMASS (Z-up): the inverse of :func:`zup_to_yup`."""
    return rotate_root(root_orient, transl, pelvis_rest, ZUP_TO_YUP.T)
