"""Exact resampling of a ``Motion`` to a target frame rate (docs/data.md: not an integer stride).

Output frame k is at time k / fps for k = 0 .. floor(duration * fps), so the first frame and the
duration are kept (the last frame too when the duration is a multiple of 1 / fps). Rotations are
slerped (all 22 joints at once), translation is interpolated linearly.
"""
from __future__ import annotations

import math

import numpy as np
import torch

from primal.body.rotations import slerp_aa
from primal.data.clip import Motion
from primal.motion.layout import FPS

_EPS = 1e-6  # in output frames: absorbs float error in duration * fps


def sample_points(num_frames: int, src_fps: float, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Source frame index i0 (T',) and weight w (T',) in [0, 1] of each output frame: x = (1-w) x[i0] + w x[i0+1]."""
    n_out = math.floor((num_frames - 1) * fps / src_fps + _EPS) + 1
    u = np.arange(n_out) * (src_fps / fps)                                  # (T',) source-frame time
    i0 = np.clip(np.floor(u + _EPS).astype(np.int64), 0, max(num_frames - 2, 0))
    w = np.clip(u - i0, 0.0, 1.0) if num_frames > 1 else np.zeros(n_out)
    return i0, w


def resample(motion: Motion, fps: float = FPS) -> Motion:
    """``motion`` resampled to ``fps``; ``source_fps`` is kept, a note records the change."""
    if math.isclose(motion.fps, fps, rel_tol=1e-9) or motion.num_frames < 2:
        return motion.replace(fps=float(fps))
    i0, w = sample_points(motion.num_frames, motion.fps, fps)
    i1 = i0 + 1
    tr = motion.transl.astype(np.float64)
    transl = (1.0 - w)[:, None] * tr[i0] + w[:, None] * tr[i1]              # (T', 3)
    aa = torch.from_numpy(np.concatenate([motion.root_orient[:, None], motion.body_pose], 1).astype(np.float64))
    rot = slerp_aa(aa[i0], aa[i1], torch.from_numpy(w)[:, None]).numpy()    # (T', 22, 3)
    return motion.replace(
        transl=transl.astype(np.float32), root_orient=rot[:, 0].astype(np.float32),
        body_pose=rot[:, 1:].astype(np.float32), fps=float(fps),
        notes=[*motion.notes, f"resampled {motion.fps:g} -> {fps:g} fps"])
