"""The SMPL-X 22-joint body skeleton (pelvis + 21 body joints): the one place that names them."""
from __future__ import annotations

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)
PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)
NUM_JOINTS = 22
NUM_BODY_JOINTS = 21  # joints 1..21 carry the body pose
NUM_BETAS = 16  # SMPL-X shape coefficients stored per motion (a body model uses its first ones)
PELVIS, LEFT_HIP, RIGHT_HIP = 0, 1, 2
FEET = (10, 11)  # left_foot, right_foot: contact joints for skating metrics
HEAD = 15


def joint_index(name: str) -> int:
    """Index of a joint by name (raises KeyError with the known names)."""
    try:
        return JOINT_NAMES.index(name)
    except ValueError:
        raise KeyError(f"unknown joint {name!r}; known: {', '.join(JOINT_NAMES)}") from None
