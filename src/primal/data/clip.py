"""The in-memory motion every reader returns (:mod:`primal.data.readers`, :mod:`primal.data.bvh`)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Motion:
    """A body motion in the Y-up world (metres, axis-angle), float32 arrays."""

    transl: np.ndarray       # (T, 3)
    root_orient: np.ndarray  # (T, 3)
    body_pose: np.ndarray    # (T, 21, 3) joints 1..21
    betas: np.ndarray        # (K,) all the file's betas; the body model takes the first it uses
    fps: float
    gender: str = "neutral"
    model_type: str = "smplx"
    source: str = ""
    source_fps: float = 0.0
    notes: list[str] = field(default_factory=list)

    @property
    def num_frames(self) -> int:
        return int(self.transl.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps

    def replace(self, **changes: Any) -> "Motion":
        return dataclasses.replace(self, **changes)
