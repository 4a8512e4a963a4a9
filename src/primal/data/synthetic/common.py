"""What the synthetic generator's modules share: subsets, rates, kinds and profiles, the records of
a plan (:class:`Segment`) and of a generated clip (:class:`SyntheticSequence`), and the batched
numpy rotations about the axes."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

TRAIN_SUBSETS: tuple[str, ...] = ("CMU", "BMLmovi", "ACCAD")
TEST_SUBSETS: tuple[str, ...] = ("HumanEva", "SFU")
FRAME_RATES: tuple[float, ...] = (30.0, 60.0, 100.0, 120.0)
KINDS: tuple[str, ...] = ("walk", "run", "turn", "idle", "jump", "mixed")
MANIFEST_NAME = "synthetic_manifest.json"
GRAVITY = 9.81
MIN_SECONDS = 4.0       # shortest clip: room for a lead-in, one jump or a few steps, and a stop

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class SyntheticProfile:
    """How much to generate: sequences per subset, seconds per sequence (uniform in the range)."""

    sequences: dict[str, int]
    seconds: tuple[float, float]
    subjects: int = 4   # subjects per subset (sequences are dealt to them in turn)


PROFILES: dict[str, SyntheticProfile] = {
    # ~6 files of 6 s: what tests and CI use
    "smoke": SyntheticProfile({"CMU": 2, "BMLmovi": 1, "ACCAD": 1, "HumanEva": 1, "SFU": 1}, (6.0, 6.0), 2),
    # 440 files of 20-40 s: 400 training sequences (~3.3 h, ~360 k frames at 30 fps) of 90 subjects, 40 test ones
    "cpu": SyntheticProfile({"CMU": 180, "BMLmovi": 120, "ACCAD": 100, "HumanEva": 16, "SFU": 24}, (20.0, 40.0), 30),
}


@dataclass
class Segment:
    """One planned piece of a sequence, in seconds from the start; speeds in m/s, turn rate in deg/s."""

    type: str                 # idle | walk | run | jump
    start: float
    end: float
    speed: float = 0.0        # requested ground speed (0 for idle and jump)
    yaw_rate: float = 0.0     # requested heading rate, deg/s (positive turns left, towards +x)
    jump_distance: float = 0.0  # m, forward, jumps only
    flight_time: float = 0.0    # s, jumps only
    takeoff: float = 0.0        # s from the sequence start, jumps only
    landing: float = 0.0        # s from the sequence start, jumps only
    backward: bool = False      # walks only: walking backwards (the body faces its heading)


@dataclass
class SyntheticSequence:
    """One generated clip: Y-up parameters (what was generated) and its plan."""

    kind: str
    fps: float
    betas: np.ndarray          # (16,)
    transl: np.ndarray         # (T, 3) Y-up
    root_orient: np.ndarray    # (T, 3) Y-up axis-angle
    body_pose: np.ndarray      # (T, 21, 3) axis-angle
    segments: list[Segment] = field(default_factory=list)

    @property
    def num_frames(self) -> int:
        return int(self.transl.shape[0])


# --------------------------------------------------------------------------------------------
# Rotations (numpy, float64, batched over leading dims)

def _rx(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(a.shape + (3, 3))
    m[..., 0, 0] = 1.0
    m[..., 1, 1], m[..., 1, 2], m[..., 2, 1], m[..., 2, 2] = c, -s, s, c
    return m


def _ry(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(a.shape + (3, 3))
    m[..., 1, 1] = 1.0
    m[..., 0, 0], m[..., 0, 2], m[..., 2, 0], m[..., 2, 2] = c, s, -s, c
    return m


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(a.shape + (3, 3))
    m[..., 2, 2] = 1.0
    m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1] = c, -s, s, c
    return m
