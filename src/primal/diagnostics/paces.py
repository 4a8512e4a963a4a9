"""Pace keeping: does a model continue a steady walk of the data at the walker's pace?

:func:`steady_moments` picks moments of the test data after a steady walk (:func:`steady_walks`, a seeded
pick); :func:`keeps_pace` continues each for the study's frames with a row's model and compares its speed
with the walk's pace, as :func:`pace_summary` does for what the data itself did next. The in-distribution
twin of the real-clip continuations (:mod:`primal.diagnostics.real_seeds`): a model that speeds up the data's
own slow walks will speed up real ones. The pick is spread over the walkers' paces (``PACE_BINS``), and each
summary has its figures per pace too: slow walks are few among the data's steady ones, and they are where a
one-frame model drifts (docs/diffusion.md#slow-walks).
"""
from __future__ import annotations

import numpy as np
import torch

from primal.data.store import MotionStore
from primal.diagnostics.measures import KEEPS_MOVING, RUNAWAY, WINDOWS_S, pelvis_speed, sequence_speeds, steady_walks
from primal.diagnostics.restarts import seed_states
from primal.eval.metrics import MetricConfig


PACE_BINS = ((0.3, 0.8), (0.8, 1.2), (1.2, float("inf")))   # m/s: slow, middle and brisk walks


def steady_moments(test: MotionStore, joints: list, cfg: MetricConfig, count: int, seed: int) -> dict:
    """Up to ``count`` moments after a steady walk in the test sequences ``joints``, taken in turn from each
    pace of ``PACE_BINS`` (a seeded random pick in each): their store frames, sequences, paces and a summary
    of what the data did next."""
    speeds = sequence_speeds(joints, cfg)
    found = np.asarray([(i, *m) for i, v in enumerate(speeds) for m in steady_walks(v, cfg.fps)], np.float64).reshape(-1, 5)
    rng = np.random.default_rng(seed)
    bins = [list(rng.permutation(np.flatnonzero((found[:, 2] >= lo) & (found[:, 2] < hi)))) for lo, hi in PACE_BINS]
    pick = [b.pop(0) for _ in range(len(found)) for b in bins if b][:count]   # round robin over the paces
    chosen = found[np.asarray(pick, int)]
    seq = chosen[:, 0].astype(int)
    return {"frame": np.asarray(test.offsets)[seq] + chosen[:, 1].astype(int), "sequence": seq, "pace": chosen[:, 2],
            "summary": pace_summary(chosen[:, 3], chosen[:, 4], chosen[:, 2]) | {"found": len(found)}}


def pace_summary(last: np.ndarray, first: np.ndarray, pace: np.ndarray) -> dict:
    """Continuations as shares of the pace they continue: over the last window (``last``) and the first
    segment (``first``), their medians, and the shares that keep moving and that run away; all of them, and
    per pace of ``PACE_BINS`` (``by_pace``; the walks' paces: ``pace``)."""
    def of(m: np.ndarray) -> dict:
        if not m.any():
            return {"moments": 0, "first_segment": None, "last_window": None, "keeps_moving": None, "runs_away": None}
        return {"moments": int(m.sum()), "first_segment": float(np.median(first[m])),
                "last_window": float(np.median(last[m])), "keeps_moving": float((last[m] >= KEEPS_MOVING).mean()),
                "runs_away": float((last[m] > RUNAWAY).mean())}
    return of(np.ones(len(last), bool)) | {"by_pace": [{"paces": [lo, hi], **of((pace >= lo) & (pace < hi))}
                                                       for lo, hi in PACE_BINS]}


def keeps_pace(gen, test: MotionStore, moments: dict, num_betas: int, cfg: MetricConfig, seed: int, frames: int,
               device: str = "cpu") -> dict:
    """``frames`` frames of the row's model from each steady-walk moment (its own betas), their speeds as
    shares of the walk's pace (:func:`pace_summary`)."""
    if not moments["frame"].size:
        return pace_summary(np.zeros(0), np.zeros(0), np.zeros(0))
    joints = gen.generate(*seed_states(test, moments["frame"], moments["sequence"], gen.required_frames, num_betas,
                                       device), frames, torch.Generator().manual_seed(seed)).joints.cpu()
    v = pelvis_speed(joints.double(), cfg).numpy() / moments["pace"][:, None]
    a, b = (int(round(t * cfg.fps)) for t in WINDOWS_S[-1])
    return pace_summary(v[:, a:b].mean(1), v[:, :gen.frames_per_segment].mean(1), moments["pace"])
