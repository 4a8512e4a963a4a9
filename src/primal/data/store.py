"""The prepared store: 30 fps Y-up sequences of one split, concatenated into memory-mappable arrays.

Layout of ``<store>/<split>/``:
  transl.npy  (F, 3)      float32  world translation (Y-up, metres)
  pose.npy    (F, 22, 3)  float32  axis-angle: root orientation then 21 body joints
  joints.npy  (F, 22, 3)  float32  FK joints of those params (world)
  betas.npy   (S, 16)     float32  one shape per sequence (zero-padded / truncated to 16)
  offsets.npy (S + 1,)    int64    sequence s spans frames offsets[s]:offsets[s+1]
  meta.json   names, subsets, source fps, genders, model types and notes per sequence
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from primal.body.skeleton import NUM_BETAS
from primal.io_utils import atomic_path
from primal.motion.layout import FPS

ARRAYS = ("transl", "pose", "joints", "betas", "offsets")


@dataclass
class SequenceRecord:
    """One prepared sequence, ready to be stored."""

    name: str
    subset: str
    transl: np.ndarray  # (T, 3)
    pose: np.ndarray    # (T, 22, 3)
    joints: np.ndarray  # (T, 22, 3)
    betas: np.ndarray   # (K,)
    source_fps: float
    gender: str = "neutral"
    model_type: str = "smplx"


def write_split(root: str | Path, records: list[SequenceRecord]) -> None:
    """Write one split atomically (the directory appears complete or not at all)."""
    lengths = [len(r.transl) for r in records]
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    betas = np.zeros((len(records), NUM_BETAS), np.float32)
    for i, r in enumerate(records):
        k = min(NUM_BETAS, len(r.betas))
        betas[i, :k] = r.betas[:k]
    cat = (lambda key, shape: np.concatenate([getattr(r, key) for r in records]).astype(np.float32)
           if records else np.zeros((0, *shape), np.float32))
    with atomic_path(root) as tmp:
        tmp.mkdir()
        np.save(tmp / "transl.npy", cat("transl", (3,)))
        np.save(tmp / "pose.npy", cat("pose", (22, 3)))
        np.save(tmp / "joints.npy", cat("joints", (22, 3)))
        np.save(tmp / "betas.npy", betas)
        np.save(tmp / "offsets.npy", offsets)
        meta = {"names": [r.name for r in records], "subsets": [r.subset for r in records],
                "source_fps": [float(r.source_fps) for r in records], "genders": [r.gender for r in records],
                "model_types": [r.model_type for r in records], "fps": FPS}
        (tmp / "meta.json").write_text(json.dumps(meta, indent=1))


class MotionStore:
    """Read-only, memory-mapped view of one split of the prepared store."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        missing = [a for a in ARRAYS if not (self.root / f"{a}.npy").exists()]
        if missing or not (self.root / "meta.json").exists():
            raise FileNotFoundError(f"{self.root}: not a prepared store split (missing {missing or ['meta.json']}); "
                                    "run `dvc repro prepare`")
        for a in ARRAYS:
            setattr(self, a, np.load(self.root / f"{a}.npy", mmap_mode="r", allow_pickle=False))
        self.meta = json.loads((self.root / "meta.json").read_text())

    def __len__(self) -> int:
        return len(self.offsets) - 1

    @property
    def lengths(self) -> np.ndarray:
        return np.diff(self.offsets)

    @property
    def num_frames(self) -> int:
        return int(self.offsets[-1])

    def sequence(self, i: int) -> dict[str, np.ndarray]:
        """Arrays of sequence ``i``: transl, pose, joints (T, ...) and betas (16,)."""
        a, b = int(self.offsets[i]), int(self.offsets[i + 1])
        return {"transl": np.asarray(self.transl[a:b]), "pose": np.asarray(self.pose[a:b]),
                "joints": np.asarray(self.joints[a:b]), "betas": np.asarray(self.betas[i]),
                "name": self.meta["names"][i], "subset": self.meta["subsets"][i]}
