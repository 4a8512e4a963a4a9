"""Export generated motions as AMASS-layout SMPL-X N ``.npz`` files (read back by ``primal.data``).

A rollout lives in the project's Y-up world (x left, y up, z forward of a body facing +z). Real
AMASS SMPL-X N files are Z-up, and :mod:`primal.data.readers` converts every AMASS file from Z-up
to Y-up on reading. So the exporter writes a faithful AMASS file: root orientation and
translation are mapped Y-up -> Z-up by :func:`primal.data.coords.yup_to_zup`, pelvis-aware with
P(beta) computed exactly as the reader computes it (:func:`primal.data.readers.as_pelvis_fn` of
the same body model and the file's 16 betas), so ``load_motion(path, body)`` gives back the
rollout's Y-up translation and rotations up to float rounding (~1e-6).

Members (all AMASS SMPL-X N keys, float64 like AMASS):
  poses (T, 165)       root 0:3 (Z-up world), body 3:66 (local), jaw, eyes, hands: zeros
  root_orient (T, 3), pose_body (T, 63), pose_hand (T, 90), pose_jaw (T, 3), pose_eye (T, 6)
  trans (T, 3)         Z-up world translation (metres)
  betas (16,), num_betas, gender, surface_model_type ('smplx'), mocap_frame_rate (30),
  mocap_time_length (seconds)
and two extras that AMASS does not have (the reader ignores them):
  joints (T, 22, 3)    the 22 body joints in the SAME Z-up world as ``trans``: a point p of the
                       Y-up world is stored as ZUP_TO_YUP^T p = (x, -z, y);
                       :func:`joints_to_yup` maps them back
  primal_meta          a JSON string (checkpoint, seed, settings, timing), when given

Writes are atomic (:func:`primal.io_utils.atomic_path`): an interrupted export leaves no file.
"""
from __future__ import annotations

import json
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from primal.body.rotations import mat_to_aa
from primal.data.coords import ZUP_TO_YUP
from primal.body.skeleton import NUM_BETAS, NUM_JOINTS
from primal.data.amass import amass_members
from primal.data.readers import as_pelvis_fn
from primal.motion.layout import FPS
from primal.io_utils import atomic_path



def _np(a) -> np.ndarray:
    if isinstance(a, torch.Tensor):
        a = a.detach().cpu().double().numpy()
    return np.asarray(a, dtype=np.float64)


def _as_aa(rotations: np.ndarray) -> np.ndarray:
    """(T, 22, 3, 3) rotation matrices or (T, 22, 3) axis-angle -> (T, 22, 3) axis-angle."""
    if rotations.ndim == 4 and rotations.shape[-2:] == (3, 3):
        return mat_to_aa(torch.from_numpy(rotations)).numpy()
    if rotations.ndim == 3 and rotations.shape[-1] == 3:
        return rotations
    raise ValueError(f"rotations must be (T, 22, 3, 3) matrices or (T, 22, 3) axis-angle, got {rotations.shape}")


def joints_to_zup(joints_yup: np.ndarray) -> np.ndarray:
    """Points (..., 3) of the Y-up world -> the Z-up AMASS world: (x, y, z) -> (x, -z, y)."""
    return np.asarray(joints_yup, np.float64) @ ZUP_TO_YUP  # row vectors: p @ R == (R^T p)^T


def joints_to_yup(joints_zup: np.ndarray) -> np.ndarray:
    """Inverse of :func:`joints_to_zup` (the reader's point map (x, y, z) -> (x, z, -y))."""
    return np.asarray(joints_zup, np.float64) @ ZUP_TO_YUP.T


def amass_arrays(transl, rotations, betas, body: Any, joints=None, fps: float = FPS,
                 gender: str = "neutral", meta: Mapping | None = None) -> dict[str, np.ndarray]:
    """The AMASS SMPL-X N members of ONE Y-up motion (numpy or torch inputs, no batch dim).

    transl (T, 3) Y-up world; rotations (T, 22, 3, 3) or (T, 22, 3) (root in the world, body
    local); betas (K,) (padded / cut to 16); body: the ``BodyModel`` (or a callable betas ->
    P(beta)) the motion was made with; joints (T, 22, 3) Y-up world or None.
    """
    transl, aa, betas = _np(transl), _as_aa(_np(rotations)), _np(betas).reshape(-1)
    t = transl.shape[0]
    if transl.shape != (t, 3) or aa.shape != (t, NUM_JOINTS, 3):
        raise ValueError(f"expected transl (T, 3) and rotations for (T, {NUM_JOINTS}) joints; "
                         f"got {transl.shape} and {aa.shape}")
    if t < 1:
        raise ValueError("cannot export a motion with no frames")
    if gender not in ("neutral", "male", "female"):
        raise ValueError(f"gender must be neutral, male or female, got {gender!r}")
    b16 = np.zeros(NUM_BETAS)
    b16[: min(NUM_BETAS, betas.size)] = betas[:NUM_BETAS]
    with warnings.catch_warnings():  # a 10-beta body ignores the extra 6, as the reader's does
        warnings.simplefilter("ignore", UserWarning)
        pelvis = as_pelvis_fn(body)(b16.astype(np.float32))  # exactly what the reader will use
    out = amass_members(aa[:, 0], transl, aa[:, 1:], b16, pelvis, fps, gender)
    out["mocap_time_length"] = np.array(t / float(fps))
    if joints is not None:
        j = _np(joints)
        if j.shape != (t, NUM_JOINTS, 3):
            raise ValueError(f"expected joints ({t}, {NUM_JOINTS}, 3), got {j.shape}")
        out["joints"] = joints_to_zup(j)
    if meta is not None:
        out["primal_meta"] = np.array(json.dumps(meta, sort_keys=True, default=str))
    for k, a in out.items():
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            raise ValueError(f"refusing to export non-finite values in {k!r}")
    return out


def write_amass_npz(path: str | Path, transl, rotations, betas, body: Any, joints=None,
                    fps: float = FPS, gender: str = "neutral", meta: Mapping | None = None) -> Path:
    """Write one Y-up motion as an AMASS-layout SMPL-X N npz at ``path`` (atomically); see
    :func:`amass_arrays` for the arguments. The name is kept as given (no ``.npz`` appended)."""
    arrays = amass_arrays(transl, rotations, betas, body, joints, fps, gender, meta)
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:  # a file object: np.savez would append .npz to a bare name
            np.savez(f, **arrays)
    return path


def read_meta(path: str | Path) -> dict:
    """The ``primal_meta`` JSON of an exported file ({} when absent)."""
    with np.load(path, allow_pickle=False) as z:
        return json.loads(str(z["primal_meta"])) if "primal_meta" in z.files else {}


def read_joints(path: str | Path) -> np.ndarray | None:
    """The exported ``joints`` (T, 22, 3) mapped back to the Y-up world, or None when absent."""
    with np.load(path, allow_pickle=False) as z:
        return joints_to_yup(z["joints"]) if "joints" in z.files else None
