"""How far real states reach in the normaliser's units: the largest |z| of real clips' canonical states, per
channel group, under the statistics training fits (``pipelines/corpus_coverage.py`` writes it beside the
corpus coverage; docs/state.md#normalization).

A real clip is cut into every ``horizon + 1``-frame window (stride :data:`STRIDE`) and canonicalised as
training windows are (:func:`primal.motion.states.make_windows`, the clip's own betas, no shape noise); its
states are standardised with the mean and the floored std that pretraining fits on the train split
(:func:`primal.data.dataset.window_statistics`, :func:`primal.motion.normalization.std_floor`, the training
seed). The target: every channel of every clip within ``|z| <= TARGET_Z``.
"""
from __future__ import annotations

import numpy as np
import torch

from primal.body.rotations import aa_to_mat
from primal.data.clip import Motion
from primal.motion.layout import LAYOUT
from primal.motion.normalization import STD_FLOORS, StateNormalizer, std_floor
from primal.motion.states import make_windows

STRIDE = 4
TARGET_Z = 10.0
GROUPS = ("transl", "rotations", "joints", "velocities")
UNITS = {"transl": "m", "rotations": "6D", "joints": "m", "velocities": "m/frame"}


def _group_slices() -> dict[str, slice]:
    return {"transl": LAYOUT.transl, "rotations": LAYOUT.rot6d, "joints": LAYOUT.joints, "velocities": LAYOUT.vels}


@torch.no_grad()
def clip_states(motion: Motion, body, horizon: int, vel_scale: float = 1.0) -> torch.Tensor:
    """(B, horizon, D) canonical states of every ``horizon + 1``-frame window of a 30 fps clip (stride
    :data:`STRIDE`; empty when the clip is shorter than one window)."""
    w = horizon + 1
    starts = list(range(0, motion.num_frames - w + 1, STRIDE))
    if not starts:
        return torch.zeros(0, horizon, LAYOUT.dim)
    idx = torch.as_tensor(starts)[:, None] + torch.arange(w)[None]
    pose = np.concatenate([motion.root_orient[:, None], motion.body_pose], 1)
    rot = aa_to_mat(torch.from_numpy(np.asarray(pose, np.float32)))[idx]
    transl = torch.from_numpy(np.asarray(motion.transl, np.float32))[idx]
    betas = torch.from_numpy(np.asarray(motion.betas, np.float32)).expand(len(starts), -1)
    return make_windows(body, betas, transl, rot, LAYOUT, vel_scale)


def channel_name(c: int) -> str:
    """A state channel's name: group, joint and component (docs/state.md)."""
    from primal.body.skeleton import JOINT_NAMES

    if c < LAYOUT.transl.stop:
        return f"transl.{'xyz'[c]}"
    if c < LAYOUT.rot6d.stop:
        j, k = divmod(c - LAYOUT.rot6d.start, 6)
        return f"rot6d.{JOINT_NAMES[j]}[{k}]"
    group, start = ("joints", LAYOUT.joints.start) if c < LAYOUT.joints.stop else ("vels", LAYOUT.vels.start)
    j, k = divmod(c - start, 3)
    return f"{group}.{JOINT_NAMES[j]}.{'xyz'[k]}"


def fitted_normalizer(mean: torch.Tensor, std: torch.Tensor, vel_scale: float = 1.0) -> StateNormalizer:
    """The normaliser pretraining fits from these statistics (its std floored by :func:`std_floor`)."""
    norm = StateNormalizer(LAYOUT.dim)
    norm.fit(mean, std, std_floor(vel_scale=vel_scale))
    return norm


def z_reach(states: dict[str, torch.Tensor], norm: StateNormalizer, vel_scale: float = 1.0) -> dict:
    """Per channel group: its std floor, its channels at the floor, the largest |z| of the clips' states under
    ``norm`` and where (clip, channel); and overall whether every channel stays within :data:`TARGET_Z`."""
    floor, std = std_floor(vel_scale=vel_scale), norm.std
    worst = {name: norm(x.reshape(-1, x.shape[-1])).abs().amax(0) for name, x in states.items() if len(x)}  # (D,)
    rows = []
    for group, sl in _group_slices().items():
        best = max(((float(z[sl].max()), clip, sl.start + int(z[sl].argmax())) for clip, z in worst.items()),
                   default=(float("nan"), "", sl.start))
        scale = vel_scale if group == "velocities" else 1.0
        rows.append({"group": group, "floor": STD_FLOORS[group] * scale, "unit": UNITS[group] if scale == 1.0 else "m/s",
                     "channels": sl.stop - sl.start, "at_floor": int((std[sl] <= floor[sl] * (1 + 1e-6)).sum()),
                     "max_abs_z": best[0], "clip": best[1], "channel": channel_name(best[2])})
    top = max((r["max_abs_z"] for r in rows), default=float("nan"))
    return {"target": TARGET_Z, "floors": dict(STD_FLOORS), "groups": rows, "max_abs_z": top,
            "passes": bool(top <= TARGET_Z), "windows": {n: int(len(x)) for n, x in states.items()}}
