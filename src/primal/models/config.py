"""Settings of PRIMAL's denoisers (InContext, AdaLN): ``conf/model/{incontext,adaln}.yaml``."""
from __future__ import annotations

from dataclasses import dataclass

from primal.motion.layout import LAYOUT


@dataclass
class DenoiserConfig:
    kind: str = "incontext"  # 'incontext' | 'adaln'
    dim_state: int = LAYOUT.dim  # 267
    d_model: int = 256
    depth: int = 10
    heads: int = 8
    ff: int = 2048
    dropout: float = 0.1
    horizon: int = 15  # N states per segment
    num_timesteps: int = 50  # T


@dataclass
class InContextConfig(DenoiserConfig):
    """InContext's settings: the paper's, plus the clean states it conditions on (docs/models.md#history)."""

    history: int = 1          # H clean states, the seed last (the paper: 1, the seed alone)
    history_stride: int = 1   # one token per state this many steps back from the seed (H-1-s, H-1-2s, ... >= 0)
