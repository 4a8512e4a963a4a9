"""Restarts: does a model start moving again from standing as often as the data does?

:func:`still_seeds` picks still moments of the test data (seeded); :func:`restarts` rolls one
segment of a row's model from each of them and compares the share that starts moving, and their
speeds, with what the data did next (:func:`speed_summary`).
"""
from __future__ import annotations

import numpy as np
import torch

from primal.body.rotations import aa_to_mat
from primal.data.store import MotionStore
from primal.diagnostics.measures import MOVING_SPEED, pelvis_speed, sequence_speeds, still_seed_frames
from primal.eval.metrics import MetricConfig


def still_seeds(test: MotionStore, joints: list, cfg: MetricConfig, count: int, seed: int) -> dict:
    """Up to ``count`` still moments of the test data (:func:`still_seed_frames`, a seeded random
    pick): their store frame indices, sequences and a summary of what the data did next."""
    speeds = sequence_speeds(joints, cfg)
    found = still_seed_frames(speeds)
    pick = np.random.default_rng(seed).permutation(len(found))[:count]
    seq = np.array([found[k][0] for k in pick], int)
    frame = np.asarray(test.offsets)[seq] + np.array([found[k][1] for k in pick], int)
    after = np.array([found[k][2] for k in pick])
    return {"frame": frame, "sequence": seq, "summary": speed_summary(after) | {"found": len(found)}}


def speed_summary(after: np.ndarray) -> dict:
    """Share of segments that start moving and the median / 90th percentile of their mean speeds."""
    if not after.size:
        return {"seeds": 0, "start": None, "median": None, "p90": None}
    return {"seeds": int(after.size), "start": float((after > MOVING_SPEED).mean()),
            "median": float(np.median(after)), "p90": float(np.quantile(after, 0.9))}


def restarts(gen, test: MotionStore, still: dict, num_betas: int, cfg: MetricConfig, seed: int,
             device: str = "cpu") -> dict:
    """One segment of the row's model from each still moment of the data (its own betas): does it
    start moving as often as the data does at the same moments?"""
    idx = still["frame"]
    if not idx.size:
        return speed_summary(np.zeros(0))
    joints = gen.generate(*seed_states(test, idx, still["sequence"], gen.required_frames, num_betas, device),
                          gen.frames_per_segment, torch.Generator().manual_seed(seed)).joints.cpu()  # one segment
    return speed_summary(pelvis_speed(joints.double(), cfg).mean(1).numpy())


def seed_states(test: MotionStore, frame: np.ndarray, sequence: np.ndarray, history: int, num_betas: int,
                device: str = "cpu") -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A rollout's initial states at store frames ``frame`` (each the seed, the last of its ``history``
    frames) of test sequences ``sequence``: (transl, rotmats, the sequence's own betas)."""
    frames = frame[:, None] + np.arange(1 - history, 1)[None]  # (S, history): the seed frame last
    tr = torch.from_numpy(np.asarray(test.transl)[frames]).float().to(device)
    rot = aa_to_mat(torch.from_numpy(np.asarray(test.pose)[frames]).float()).to(device)
    betas = torch.zeros(len(frame), num_betas)
    src = torch.from_numpy(np.array(test.betas, np.float32))[sequence, :num_betas]
    betas[:, : src.shape[1]] = src
    return tr, rot, betas.to(device)
