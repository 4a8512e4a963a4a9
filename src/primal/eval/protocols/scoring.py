"""Scoring generated and real motion: the pose distance for ARD, per-sequence metrics, their
summaries and the per-frame curves for figures."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from primal.data.store import MotionStore
from primal.eval.metrics import (MetricConfig, NrdfAdapter, PoseManifold, ancr, ard, asr, asr_gmd, facing_error,
                                 velocity_error)


def build_pose_distance(train_store: MotionStore | None, kind: str = "manifold", max_poses: int | None = 200_000,
                        seed: int = 0, joint_reduce: str = "mean", candidates: int = 32,
                        nrdf_path: str | None = None, device: str = "cpu"):
    """The ARD model: a :class:`PoseManifold` over (subsampled, seeded) training body poses, or a
    user-provided NRDF export (``kind='nrdf'``). Only the sampled frames are read from the store."""
    if kind == "nrdf":
        if not nrdf_path:
            raise ValueError("eval.ard.kind=nrdf needs eval.ard.nrdf_path (NRDF is not shipped with primal)")
        return NrdfAdapter(nrdf_path, device=device)
    if kind != "manifold":
        raise ValueError(f"eval.ard.kind must be 'manifold' or 'nrdf', got {kind!r}")
    if train_store is None or train_store.num_frames == 0:
        raise ValueError("ARD needs training poses: the prepared train split is empty")
    total = train_store.num_frames
    if max_poses is not None and total > max_poses:
        rng = np.random.default_rng(int(seed))
        idx = np.sort(rng.choice(total, size=int(max_poses), replace=False))
    else:
        idx = np.arange(total)
    ref = np.asarray(train_store.pose[idx])[:, 1:]                       # (M, 21, 3) axis-angle
    pm = PoseManifold(ref, rep="aa", joint_reduce=joint_reduce, candidates=candidates, device=device)
    pm.total_poses = int(total)
    return pm


def ard_unit(pose_distance) -> str:
    """A one-line statement of ARD's unit for captions."""
    if isinstance(pose_distance, PoseManifold):
        per = "rad/joint" if pose_distance.joint_reduce == "mean" else "rad"
        return (f"{per} (per frame, the {'mean' if per == 'rad/joint' else 'sum'} over body joints of the geodesic "
                f"angle to the nearest of {len(pose_distance)} training poses, averaged over frames; licence-free "
                f"PoseManifold), not the paper's NRDF distance")
    return f"the units of the user's pose-distance model ({type(pose_distance).__name__})"


def describe_pose_distance(pose_distance) -> dict[str, Any]:
    d = pose_distance.describe() if hasattr(pose_distance, "describe") else {"kind": type(pose_distance).__name__}
    return {**d, "unit_note": ard_unit(pose_distance)}


def score_realism(joints: torch.Tensor, poses: torch.Tensor | None, cfg: MetricConfig,
                  pose_distance=None) -> dict[str, np.ndarray]:
    """Per-sequence ASR, ASR (GMD), ANCR and ARD of world joints (B, T, 22, 3) and body poses
    (B, T, 21, ...) -> {metric: (B,) float64}."""
    out = {"asr": asr(joints, cfg).values.numpy(), "asr_gmd": asr_gmd(joints, cfg).values.numpy(),
           "ancr": ancr(joints, cfg).values.numpy()}
    if pose_distance is not None and poses is not None:
        out["ard"] = ard(poses, pose_distance).values.numpy()
    else:
        out["ard"] = np.full(joints.shape[0], np.nan)
    return out


def traces(joints: torch.Tensor, cfg: MetricConfig) -> dict[str, np.ndarray]:
    """Per-frame curves for figures, averaged over sequences: the lower foot's height (T,), the
    pelvis horizontal speed in m/s (T,; frame 0 = NaN), and sequence 0's two foot heights (T, 2)."""
    j = joints.to(torch.float64)
    up, hor = cfg.up_axis, list(cfg.horizontal_axes)
    feet = j[:, :, list(cfg.foot_joints), up] - cfg.floor_height           # (B, T, F)
    pel = j[:, :, cfg.pelvis_joint][..., hor]                              # (B, T, 2)
    speed = (pel[:, 1:] - pel[:, :-1]).norm(dim=-1) * cfg.fps              # (B, T-1)
    speed = torch.cat([torch.full_like(speed[:, :1], float("nan")), speed], 1)
    return {"foot_height": feet.min(-1).values.mean(0).numpy(), "speed": speed.mean(0).numpy(),
            "foot_height_example": feet[0].numpy()}


def finite_mean(x) -> float | None:
    x = np.asarray(x, np.float64)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else None


def finite_means_by_group(values: Mapping[str, np.ndarray],
                          groups: Mapping[str, Sequence[Any]] | None = None) -> dict[str, Any]:
    """Means of the finite per-sequence values, overall and per group ({group_name: per-sequence
    labels}); ``non_finite`` counts the sequences that had a NaN or inf value."""
    n = len(next(iter(values.values())))
    out: dict[str, Any] = {k: finite_mean(v) for k, v in values.items()}
    out["num_sequences"] = int(n)
    bad = np.zeros(n, bool)
    for v in values.values():
        bad |= ~np.isfinite(np.asarray(v, np.float64))
    out["non_finite"] = int(bad.sum())  # sequences with a NaN / inf metric, left out of that metric's mean
    for gname, labels in (groups or {}).items():
        labels = [str(x) for x in labels]
        sub = {}
        for lab in dict.fromkeys(labels):
            m = np.array([x == lab for x in labels])
            sub[lab] = {**{k: finite_mean(np.asarray(v)[m]) for k, v in values.items()}, "num_sequences": int(m.sum())}
        out[f"by_{gname}"] = sub
    return out


def control_errors(joints: torch.Tensor, goals: Mapping[str, np.ndarray], cfg: MetricConfig) -> dict[str, np.ndarray]:
    """Per-sequence CBG errors against the goals of :func:`~primal.eval.protocols.runs.cbg_goals`."""
    ve = velocity_error(joints, torch.from_numpy(goals["velocity"]), cfg=cfg).values.numpy()
    fe = facing_error(joints, torch.from_numpy(goals["direction"]), cfg=cfg, mode="angle").values.numpy()
    return {"velocity_error": ve, "facing_error_deg": np.rad2deg(fe)}


def speed_by_goal(joints: torch.Tensor, speeds: np.ndarray, cfg: MetricConfig) -> dict[str, np.ndarray]:
    """Mean pelvis speed curve (T,) per goal speed: {'speed@<s>': curve}."""
    out = {}
    for s in dict.fromkeys(speeds.tolist()):
        m = torch.as_tensor(speeds == s)
        out[f"speed@{s:g}"] = traces(joints[m], cfg)["speed"]
    return out


def target_errors(joints: torch.Tensor, targets: np.ndarray, cfg: MetricConfig, radius: float) -> dict[str, np.ndarray]:
    """Per-sequence target reaching against world targets (B, 2) (x, z): ``target_error`` = the
    closest the pelvis comes (min over frames of the horizontal distance, m), ``final_distance``
    at the last frame, ``reached`` = 1.0 when the closest is within ``radius`` m."""
    pel = joints.to(torch.float64)[:, :, cfg.pelvis_joint][..., list(cfg.horizontal_axes)].numpy()   # (B, T, 2)
    dist = np.linalg.norm(pel - np.asarray(targets, np.float64)[:, None], axis=-1)                   # (B, T)
    closest = dist.min(1)
    return {"target_error": closest, "final_distance": dist[:, -1], "reached": (closest <= radius).astype(np.float64)}
