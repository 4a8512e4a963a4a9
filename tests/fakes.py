"""Small fake data shared by tests (not a fixture file: import what you need)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from primal.body.models import MannequinBody
from primal.data.store import SequenceRecord, write_split


def smooth_motion(frames: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A smooth random motion: transl (T, 3), pose (T, 22, 3) axis-angle, betas (16,)."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None] / 30.0
    phase = rng.uniform(0, 2 * np.pi, (1, 22, 3))
    pose = 0.25 * np.sin(2 * np.pi * 1.2 * t[:, :, None] + phase) * rng.uniform(0.2, 1, (1, 22, 3))
    pose[:, 0] = [0.0, 1.0, 0.0] * t + 0.05 * np.sin(t)
    transl = np.concatenate([0.8 * t, 0.95 + 0.02 * np.sin(8 * t), 0.3 * t], axis=1)
    return transl.astype(np.float32), pose.astype(np.float32), rng.normal(0, 0.5, 16).astype(np.float32)


def write_fake_store(root: str | Path, sequences: int = 3, frames: int = 60) -> Path:
    """A prepared store with smooth random train and test sequences."""
    body = MannequinBody()
    root = Path(root)
    for split, offset in (("train", 0), ("test", 100)):
        records = []
        for i in range(sequences):
            transl, pose, betas = smooth_motion(frames, offset + i)
            with torch.no_grad():
                joints = body.joints(torch.from_numpy(betas), torch.from_numpy(transl),
                                     torch.from_numpy(pose[:, 0]), torch.from_numpy(pose[:, 1:])).numpy()
            records.append(SequenceRecord(f"S/s{i}/seq{i}", "CMU" if split == "train" else "SFU", transl, pose,
                                          joints, betas, 120.0))
        write_split(root / split, records)
    return root
