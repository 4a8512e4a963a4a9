"""The AMASS SMPL-X N members of one Y-up motion: the one writer of that layout.

Root orientation and translation go Y-up -> Z-up pelvis-aware (:func:`primal.data.coords.yup_to_zup`
with the P(beta) the reader will use); ``poses`` is the full SMPL-X width (root 0:3, body 3:66, jaw,
eyes, hands 75:165), float64 like AMASS. The synthetic dataset, the exporter and the benchmarks'
fake AMASS files all write through :func:`amass_members`.
"""
from __future__ import annotations

import numpy as np

from primal.body.skeleton import NUM_BETAS
from primal.data.coords import yup_to_zup
from primal.data.readers import POSES_WIDTH


def amass_members(root_orient, transl, body_pose, betas, pelvis, fps: float, gender: str = "neutral",
                  pose_hand=None) -> dict[str, np.ndarray]:
    """root_orient (T, 3) and transl (T, 3) in the Y-up world, body_pose (T, 21, 3) or (T, 63)
    axis-angle, betas (NUM_BETAS,), pelvis P(beta) (3,), fps; pose_hand (T, 90) or None (zeros)."""
    root, trans = yup_to_zup(root_orient, transl, pelvis)
    n = root.shape[0]
    pose_body = np.asarray(body_pose).reshape(n, 63)
    poses = np.zeros((n, POSES_WIDTH["smplx"]))
    poses[:, :3], poses[:, 3:66] = root, pose_body
    hand = np.zeros((n, 90)) if pose_hand is None else np.asarray(pose_hand, np.float64)
    poses[:, 75:] = hand
    return {
        "poses": poses, "root_orient": root.copy(), "pose_body": pose_body.copy(),
        "pose_hand": hand.copy(), "pose_jaw": np.zeros((n, 3)), "pose_eye": np.zeros((n, 6)),
        "trans": trans, "betas": np.asarray(betas).astype(np.float64), "num_betas": np.array(NUM_BETAS),
        "gender": np.array(gender), "surface_model_type": np.array("smplx"),
        "mocap_frame_rate": np.array(float(fps)),
    }
