"""Pace keeping: does a model continue a steady walk of the data at the walker's pace?

:func:`steady_moments` picks moments of the test data after a steady walk (:func:`steady_walks`, a seeded
pick); :func:`keeps_pace` continues each for the study's frames with a row's model and compares its speed
with the walk's pace, as :func:`pace_summary` does for what the data itself did next. The in-distribution
twin of the real-clip continuations (:mod:`primal.diagnostics.real_seeds`): a model that speeds up the data's
own slow walks will speed up real ones.
"""
from __future__ import annotations

import numpy as np
import torch

from primal.data.store import MotionStore
from primal.diagnostics.measures import KEEPS_MOVING, RUNAWAY, WINDOWS_S, pelvis_speed, sequence_speeds, steady_walks
from primal.diagnostics.restarts import seed_states
from primal.eval.metrics import MetricConfig


def steady_moments(test: MotionStore, joints: list, cfg: MetricConfig, count: int, seed: int) -> dict:
    """Up to ``count`` moments after a steady walk in the test sequences ``joints`` (a seeded random pick):
    their store frames, sequences, paces and a summary of what the data did next."""
    speeds = sequence_speeds(joints, cfg)
    found = [(i, *m) for i, v in enumerate(speeds) for m in steady_walks(v, cfg.fps)]
    pick = np.random.default_rng(seed).permutation(len(found))[:count]
    chosen = np.asarray([found[k] for k in pick], np.float64).reshape(-1, 5)
    seq = chosen[:, 0].astype(int)
    return {"frame": np.asarray(test.offsets)[seq] + chosen[:, 1].astype(int), "sequence": seq, "pace": chosen[:, 2],
            "summary": pace_summary(chosen[:, 3], chosen[:, 4]) | {"found": len(found)}}


def pace_summary(last: np.ndarray, first: np.ndarray) -> dict:
    """Continuations as shares of the pace they continue: over the last window (``last``) and the first
    segment (``first``), their medians, and the shares that keep moving and that run away."""
    if not last.size:
        return {"moments": 0, "first_segment": None, "last_window": None, "keeps_moving": None, "runs_away": None}
    return {"moments": int(last.size), "first_segment": float(np.median(first)), "last_window": float(np.median(last)),
            "keeps_moving": float((last >= KEEPS_MOVING).mean()), "runs_away": float((last > RUNAWAY).mean())}


def keeps_pace(gen, test: MotionStore, moments: dict, num_betas: int, cfg: MetricConfig, seed: int, frames: int,
               device: str = "cpu") -> dict:
    """``frames`` frames of the row's model from each steady-walk moment (its own betas), their speeds as
    shares of the walk's pace (:func:`pace_summary`)."""
    if not moments["frame"].size:
        return pace_summary(np.zeros(0), np.zeros(0))
    joints = gen.generate(*seed_states(test, moments["frame"], moments["sequence"], gen.required_frames, num_betas,
                                       device), frames, torch.Generator().manual_seed(seed)).joints.cpu()
    v = pelvis_speed(joints.double(), cfg).numpy() / moments["pace"][:, None]
    a, b = (int(round(t * cfg.fps)) for t in WINDOWS_S[-1])
    return pace_summary(v[:, a:b].mean(1), v[:, :gen.frames_per_segment].mean(1))
