"""Motion metrics (docs/evaluation.md) on world-frame joint sequences, Y-up, metres, 30 fps.

Every threshold and joint index lives in :class:`MetricConfig`; every metric returns a
:class:`MetricResult` (one value per sequence plus their mean), so numbers can always be reported
together with the settings that produced them (see :func:`summarize`).

Inputs
------
- Joint sequences: ``(B, T, 22, 3)`` or ``(T, 22, 3)`` (torch or numpy), or a list/tuple of
  ``(T_i, 22, 3)`` sequences of different lengths (each is scored on its own; the mean is the
  unweighted mean over sequences). Unbatched input gives ``values`` of shape ``(1,)``.
- Body poses (ARD): the 21 body-joint rotations (SMPL-X joints 1..21, no root) per frame, as
  quaternions ``(..., 21, 4)`` (roma's XYZW order by default), rotation matrices ``(..., 21, 3, 3)``,
  6D ``(..., 21, 6)`` (the project's first-two-rows convention) or axis-angle ``(..., 21, 3)``.
  Leading dims ``(B, T)``, ``(T,)`` or none.
- Planar (ground) vectors are given as ``(x, z)`` pairs in world metres (or m/s).

Definitions (h = height above ``floor_height`` along the up axis, "horizontal" = the two other axes)
------------------------------------------------------------------------------------------------
- ASR (PRIMAL, default): for t in 1..T-1 and each foot f in ``foot_joints``,
  ``v_f(t) = fps * || p_f(t) - p_f(t-1) ||_horizontal`` (m/s). Frame t skates iff BOTH feet satisfy
  ``|h_f(t)| < contact_height`` AND BOTH feet satisfy ``v_f(t) > skate_speed`` (strict).
  ASR = #skating frames / (T - 1).
- ASR, GMD/OmniControl variant (:func:`asr_gmd`): ``v_f`` as above, then smoothed by a centred
  moving average over ``gmd_window`` samples of the series v_f(1..T-1) (window t-(w-1)//2 .. t+w//2,
  i.e. t-2..t+2 for w = 5, truncated at the ends, averaging only the samples inside). Frame t skates
  iff EITHER foot has ``h_f(t) < gmd_contact_height`` (signed height: a foot under the floor is in
  contact) AND its own smoothed speed ``> gmd_skate_speed``. ASR_gmd = #skating frames / (T - 1).
- ANCR: frame t in 0..T-1 collides iff ``min_j h_j(t) < penetration_height`` over all 22 joints.
  ANCR = 1 - #colliding frames / T.
- ARD: see :class:`PoseManifold` (default, licence-free) and :class:`NrdfAdapter`; per-frame
  distances averaged over frames, then over sequences.
- Velocity error: pelvis horizontal position p(t) (or the mean over all joints with
  ``joint=None``); mean velocity from frame s = ``start_frame`` is the mean of the backward
  differences ``fps * (p(t) - p(t-1))`` for t = s+1..T-1, i.e. ``fps * (p(T-1) - p(s)) / (T-1-s)``;
  error = || mean velocity - goal || in m/s.
- Facing error: facing direction z(t) from the hips: x = J_lhip - J_rhip with its vertical part
  removed, normalised; z = x cross up (forward; for Y-up and x = +X this is +Z), as a unit ground
  vector. With the goal direction r normalised on the ground, ``mode="angle"`` (default) gives the
  mean over t = s..T-1 of the unsigned angle between z(t) and r in radians (in [0, pi]);
  ``mode="l2"`` gives the mean of || z(t) - r || (unitless, in [0, 2]).
- Target error: min over t = 0..T-1 of || p(t) - p(0) - offset || in metres (pelvis, ground plane).
"""
from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import roma
import torch

from primal.body.rotations import sixd_to_mat
from primal.body.skeleton import FEET, LEFT_HIP, NUM_BODY_JOINTS, PELVIS, RIGHT_HIP
from primal.motion.layout import FPS

__all__ = [
    "MetricConfig", "MetricResult", "PoseDistance", "PoseManifold", "NrdfAdapter",
    "asr", "asr_gmd", "ancr", "ard", "velocity_error", "facing_error", "facing_directions",
    "target_error",
    "summarize", "poses_to_matrices", "pose_geodesic",
]


# ----------------------------------------------------------------------------------------------
# configuration and results
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class MetricConfig:
    """Every threshold and index used by the metrics (docs/evaluation.md defaults)."""

    fps: float = FPS
    up_axis: int = 1                      # Y-up world
    floor_height: float = 0.0             # heights are measured from here (m)
    foot_joints: tuple[int, ...] = FEET   # (10, 11): left_foot, right_foot
    pelvis_joint: int = PELVIS
    left_hip: int = LEFT_HIP
    right_hip: int = RIGHT_HIP
    # ASR (PRIMAL)
    contact_height: float = 0.05          # |h| < this: foot low (m)
    skate_speed: float = 0.15             # horizontal speed > this: foot sliding (m/s)
    # ASR, GMD/OmniControl variant
    gmd_contact_height: float = 0.05      # h < this: foot in contact (m)
    gmd_skate_speed: float = 0.5          # window-averaged horizontal speed > this (m/s)
    gmd_window: int = 5                   # frames in the centred moving average
    # ANCR
    penetration_height: float = -0.05     # lowest joint below this: collision (m)
    # control errors
    control_start_frame: int = 30         # errors measured from this frame on

    def __post_init__(self) -> None:
        if self.up_axis not in (0, 1, 2):
            raise ValueError(f"up_axis must be 0, 1 or 2, got {self.up_axis}")
        if self.fps <= 0:
            raise ValueError(f"fps must be positive, got {self.fps}")
        if self.gmd_window < 1:
            raise ValueError(f"gmd_window must be >= 1, got {self.gmd_window}")
        object.__setattr__(self, "foot_joints", tuple(int(j) for j in self.foot_joints))

    @property
    def horizontal_axes(self) -> tuple[int, int]:
        return tuple(a for a in range(3) if a != self.up_axis)  # type: ignore[return-value]

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["foot_joints"] = list(self.foot_joints)
        return d


@dataclass
class MetricResult:
    """``values``: one float64 value per sequence (B,); ``mean``: their mean; ``frames``: optional
    per-frame detail (B, T') for equal-length batches (skating / colliding flags, distances)."""

    values: torch.Tensor
    mean: float
    frames: torch.Tensor | None = field(default=None, repr=False)

    def __float__(self) -> float:
        return self.mean


def _result(values: torch.Tensor, frames: torch.Tensor | None = None) -> MetricResult:
    values = values.detach().to("cpu", torch.float64).reshape(-1)
    return MetricResult(values=values, mean=float(values.mean()) if values.numel() else float("nan"),
                        frames=None if frames is None else frames.detach().cpu())


def _to_tensor(x: Any) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x.detach()
    return torch.as_tensor(np.asarray(x))


def _joint_batch(joints: Any) -> torch.Tensor:
    j = _to_tensor(joints).to(torch.float64)
    if j.dim() == 3:
        j = j.unsqueeze(0)
    if j.dim() != 4 or j.shape[-1] != 3:
        raise ValueError(f"joints must be (B, T, J, 3) or (T, J, 3), got {tuple(j.shape)}")
    return j


def _is_ragged(x: Any) -> bool:
    return isinstance(x, (list, tuple)) and len(x) > 0 and not isinstance(x[0], (int, float))


def _ragged(fn: Callable[..., MetricResult], seqs: Sequence[Any], *args: Any,
            **kwargs: Any) -> MetricResult:
    vals = [fn(s, *args, **kwargs).values for s in seqs]
    return _result(torch.cat(vals))


def _heights(j: torch.Tensor, cfg: MetricConfig) -> torch.Tensor:
    return j[..., cfg.up_axis] - cfg.floor_height


def _horizontal(j: torch.Tensor, cfg: MetricConfig) -> torch.Tensor:
    return j[..., list(cfg.horizontal_axes)]


def _foot_speeds(j: torch.Tensor, cfg: MetricConfig) -> torch.Tensor:
    """(B, T, J, 3) -> horizontal speeds of the feet (B, T-1, F) in m/s, for frames 1..T-1."""
    feet = _horizontal(j[:, :, list(cfg.foot_joints)], cfg)
    return (feet[:, 1:] - feet[:, :-1]).norm(dim=-1) * cfg.fps


def _need_frames(j: torch.Tensor, n: int, name: str) -> None:
    if j.shape[1] < n:
        raise ValueError(f"{name} needs at least {n} frames, got {j.shape[1]}")


# ----------------------------------------------------------------------------------------------
# foot skating and penetration
# ----------------------------------------------------------------------------------------------

def asr(joints: Any, cfg: MetricConfig | None = None) -> MetricResult:
    """Average skating ratio, PRIMAL's definition (module docstring). ``frames``: (B, T-1) bool."""
    cfg = cfg or MetricConfig()
    if _is_ragged(joints):
        return _ragged(asr, joints, cfg)
    j = _joint_batch(joints)
    _need_frames(j, 2, "asr")
    h = _heights(j[:, 1:, list(cfg.foot_joints)], cfg)            # (B, T-1, F)
    low = (h.abs() < cfg.contact_height).all(dim=-1)
    fast = (_foot_speeds(j, cfg) > cfg.skate_speed).all(dim=-1)
    skate = low & fast
    return _result(skate.to(torch.float64).mean(dim=1), skate)


def _centred_moving_average(x: torch.Tensor, window: int) -> torch.Tensor:
    """Moving average over dim 1 of (B, N, F): samples t-(w-1)//2 .. t+w//2, truncated at ends."""
    n = x.shape[1]
    c = torch.cat([torch.zeros_like(x[:, :1]), x.cumsum(dim=1)], dim=1)  # c[k] = sum x[:k]
    t = torch.arange(n, device=x.device)
    lo = (t - (window - 1) // 2).clamp(min=0)
    hi = (t + window // 2 + 1).clamp(max=n)
    return (c[:, hi] - c[:, lo]) / (hi - lo).to(x.dtype).view(1, -1, 1)


def asr_gmd(joints: Any, cfg: MetricConfig | None = None) -> MetricResult:
    """Skating ratio, GMD/OmniControl variant (either foot, window-averaged speed; module
    docstring). ``frames``: (B, T-1) bool."""
    cfg = cfg or MetricConfig()
    if _is_ragged(joints):
        return _ragged(asr_gmd, joints, cfg)
    j = _joint_batch(joints)
    _need_frames(j, 2, "asr_gmd")
    h = _heights(j[:, 1:, list(cfg.foot_joints)], cfg)
    speed = _centred_moving_average(_foot_speeds(j, cfg), cfg.gmd_window)
    skate = ((h < cfg.gmd_contact_height) & (speed > cfg.gmd_skate_speed)).any(dim=-1)
    return _result(skate.to(torch.float64).mean(dim=1), skate)


def ancr(joints: Any, cfg: MetricConfig | None = None) -> MetricResult:
    """Average non-collision ratio (module docstring). ``frames``: (B, T) bool, True = collides."""
    cfg = cfg or MetricConfig()
    if _is_ragged(joints):
        return _ragged(ancr, joints, cfg)
    j = _joint_batch(joints)
    _need_frames(j, 1, "ancr")
    lowest = _heights(j, cfg).min(dim=-1).values                   # (B, T)
    collide = lowest < cfg.penetration_height
    return _result(1.0 - collide.to(torch.float64).mean(dim=1), collide)


# ----------------------------------------------------------------------------------------------
# control errors
# ----------------------------------------------------------------------------------------------

def _planar_track(x: Any, cfg: MetricConfig, joint: int | None) -> torch.Tensor:
    """(B, T, 22, 3) / (T, 22, 3) joints, or (B, T, 2) / (T, 2) ground (x, z) positions -> (B, T, 2).
    ``joint=None`` averages all joints."""
    t = _to_tensor(x).to(torch.float64)
    if t.shape[-1] == 2:
        if t.dim() == 2:
            t = t.unsqueeze(0)
        if t.dim() != 3:
            raise ValueError(f"planar positions must be (B, T, 2) or (T, 2), got {tuple(t.shape)}")
        return t
    j = _joint_batch(t)
    pts = j.mean(dim=2) if joint is None else j[:, :, joint]
    return _horizontal(pts, cfg)


def _goal(goal: Any, batch: int, name: str) -> torch.Tensor:
    g = _to_tensor(goal).to(torch.float64)
    if g.shape[-1] != 2 or g.dim() > 2:
        raise ValueError(f"{name} must be (2,) or (B, 2) ground (x, z) values, got {tuple(g.shape)}")
    g = g.reshape(-1, 2)
    if g.shape[0] not in (1, batch):
        raise ValueError(f"{name} has {g.shape[0]} rows for a batch of {batch}")
    return g.expand(batch, 2)


def velocity_error(pelvis_xz_or_joints: Any, goal_velocity_xz_m_per_s: Any,
                   start_frame: int | None = None, cfg: MetricConfig | None = None,
                   joint: int | None = PELVIS) -> MetricResult:
    """|| mean horizontal velocity from ``start_frame`` on - goal || in m/s (module docstring).

    ``pelvis_xz_or_joints``: joints (B, T, 22, 3) / (T, 22, 3) or ground positions (B, T, 2) / (T, 2)
    in (x, z) order; ``goal_velocity_xz_m_per_s``: (2,) or (B, 2). ``start_frame`` defaults to
    ``cfg.control_start_frame`` (30). ``joint``: which joint is tracked (None = mean of all)."""
    cfg = cfg or MetricConfig()
    s = cfg.control_start_frame if start_frame is None else int(start_frame)
    p = _planar_track(pelvis_xz_or_joints, cfg, joint)
    if p.shape[1] < s + 2:
        raise ValueError(f"velocity_error from frame {s} needs at least {s + 2} frames, got {p.shape[1]}")
    mean_v = (p[:, -1] - p[:, s]) * cfg.fps / (p.shape[1] - 1 - s)
    err = (mean_v - _goal(goal_velocity_xz_m_per_s, p.shape[0], "goal velocity")).norm(dim=-1)
    return _result(err)


def facing_directions(joints: Any, cfg: MetricConfig | None = None) -> torch.Tensor:
    """Unit ground facing directions (B, T, 2) in (x, z) from the hips (module docstring)."""
    cfg = cfg or MetricConfig()
    j = _joint_batch(joints)
    x = j[:, :, cfg.left_hip] - j[:, :, cfg.right_hip]
    x = x.clone()
    x[..., cfg.up_axis] = 0.0
    x = x / x.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    up = torch.zeros(3, dtype=x.dtype)
    up[cfg.up_axis] = 1.0
    z = torch.cross(x, up.expand_as(x), dim=-1)
    return _horizontal(z, cfg)


def facing_error(joints: Any, goal_dir: Any, start_frame: int | None = None,
                 cfg: MetricConfig | None = None, mode: str = "angle") -> MetricResult:
    """Mean facing error over frames ``start_frame``..T-1 (module docstring).

    ``goal_dir``: ground direction (x, z), (2,) or (B, 2), any non-zero length (normalised here).
    ``mode="angle"``: mean unsigned angle in radians; ``mode="l2"``: mean || z - r_goal ||."""
    cfg = cfg or MetricConfig()
    if mode not in ("angle", "l2"):
        raise ValueError(f"mode must be 'angle' or 'l2', got {mode!r}")
    s = cfg.control_start_frame if start_frame is None else int(start_frame)
    z = facing_directions(joints, cfg)
    if z.shape[1] <= s:
        raise ValueError(f"facing_error from frame {s} needs more than {s} frames, got {z.shape[1]}")
    z = z[:, s:]
    r = _goal(goal_dir, z.shape[0], "goal direction")
    r = r / r.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    r = r.unsqueeze(1)
    if mode == "l2":
        per_frame = (z - r).norm(dim=-1)
    else:
        cross = z[..., 0] * r[..., 1] - z[..., 1] * r[..., 0]
        dot = (z * r).sum(dim=-1)
        per_frame = torch.atan2(cross.abs(), dot)
    return _result(per_frame.mean(dim=1), per_frame)


def target_error(joints: Any, offset_xz: Any, cfg: MetricConfig | None = None,
                 joint: int | None = PELVIS) -> MetricResult:
    """min over frames of || p(t) - p(0) - offset || in metres (pelvis on the ground plane).

    ``joints``: (B, T, 22, 3) / (T, 22, 3) or ground positions (B, T, 2) / (T, 2);
    ``offset_xz``: (2,) or (B, 2) world (x, z) offset from the start position."""
    cfg = cfg or MetricConfig()
    p = _planar_track(joints, cfg, joint)
    off = _goal(offset_xz, p.shape[0], "offset").unsqueeze(1)
    d = (p - p[:, :1] - off).norm(dim=-1)                          # (B, T)
    return _result(d.min(dim=1).values, d)


# ----------------------------------------------------------------------------------------------
# pose realism: ARD
# ----------------------------------------------------------------------------------------------

_REPS = ("auto", "quat", "mat", "6d", "aa")


def _detect_rep(shape: tuple[int, ...]) -> str:
    if len(shape) >= 3 and shape[-2:] == (3, 3) and shape[-3] == NUM_BODY_JOINTS:
        return "mat"
    if len(shape) >= 2 and shape[-2] == NUM_BODY_JOINTS:
        rep = {4: "quat", 6: "6d", 3: "aa"}.get(shape[-1])
        if rep:
            return rep
    raise ValueError(
        f"cannot read body poses of shape {shape}: expected (..., {NUM_BODY_JOINTS}, 4) quaternions, "
        f"(..., {NUM_BODY_JOINTS}, 3, 3) matrices, (..., {NUM_BODY_JOINTS}, 6) 6D or "
        f"(..., {NUM_BODY_JOINTS}, 3) axis-angle (body joints 1..21 only, no root: "
        f"pass poses[..., 1:, ...] for 22-joint input)")


def poses_to_matrices(poses: Any, rep: str = "auto", quat_order: str = "xyzw",
                      dtype: torch.dtype = torch.float64) -> tuple[tuple[int, ...], torch.Tensor]:
    """Body poses in any supported representation -> (leading shape, matrices (N, 21, 3, 3))."""
    if rep not in _REPS:
        raise ValueError(f"rep must be one of {_REPS}, got {rep!r}")
    if quat_order not in ("xyzw", "wxyz"):
        raise ValueError(f"quat_order must be 'xyzw' or 'wxyz', got {quat_order!r}")
    p = _to_tensor(poses).to(dtype)
    if rep == "auto":
        rep = _detect_rep(tuple(p.shape))
    nd = 2 if rep == "mat" else 1
    lead = tuple(p.shape[:-(nd + 1)])
    if p.shape[-(nd + 1)] != NUM_BODY_JOINTS:
        raise ValueError(f"expected {NUM_BODY_JOINTS} body joints, got poses of shape {tuple(p.shape)}")
    p = p.reshape(-1, *p.shape[-(nd + 1):])
    if rep == "mat":
        m = p
    elif rep == "quat":
        q = p if quat_order == "xyzw" else p[..., [1, 2, 3, 0]]
        q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        m = roma.unitquat_to_rotmat(q)
    elif rep == "6d":
        m = sixd_to_mat(p)
    else:
        m = roma.rotvec_to_rotmat(p)
    return lead, m


def _pair_angles(rq: torch.Tensor, rr: torch.Tensor, shared: bool) -> torch.Tensor:
    """Per-joint geodesic angles (rad) between query matrices rq (Q, 21, 3, 3) and references
    rr: (K, 21, 3, 3) shared by all queries, or (Q, K, 21, 3, 3) per query -> (Q, K, 21).
    theta = atan2(|vee(R - R^T)| / 2, (tr R - 1) / 2) with R = Rq^T Rr: stable at small angles."""
    eq = "qjab,kjac->qkjbc" if shared else "qjab,qkjac->qkjbc"
    rel = torch.einsum(eq, rq, rr)
    tr = rel.diagonal(dim1=-2, dim2=-1).sum(-1)
    skew = torch.stack([rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0],
                        rel[..., 1, 0] - rel[..., 0, 1]], dim=-1)
    return torch.atan2(skew.norm(dim=-1) * 0.5, (tr - 1.0) * 0.5)


def pose_geodesic(poses_a: Any, poses_b: Any, rep: str = "auto", quat_order: str = "xyzw",
                  joint_reduce: str = "mean") -> torch.Tensor:
    """Pose distance between matched poses (same leading shape): per-joint rotation angle of
    R_a^T R_b (rad, in [0, pi]), reduced over the 21 joints by mean (default) or sum."""
    lead, ma = poses_to_matrices(poses_a, rep, quat_order)
    lead_b, mb = poses_to_matrices(poses_b, rep, quat_order)
    if lead != lead_b:
        raise ValueError(f"pose batches differ: {lead} vs {lead_b}")
    ang = _pair_angles(ma, mb.unsqueeze(1), shared=False)[:, 0]        # (N, 21)
    d = ang.mean(-1) if joint_reduce == "mean" else ang.sum(-1)
    return d.reshape(lead)


class PoseDistance(Protocol):
    """Anything that maps body poses (..., 21, rep) to per-pose distances (...)."""

    def distance(self, poses: Any, rep: str = "auto") -> torch.Tensor: ...


class PoseManifold:
    """Licence-free ARD: distance of a pose to its nearest neighbour in a reference set of natural
    (training) poses.

    Distance (the exact formula): for a query pose q and reference pose r with body-joint rotations
    Q_j, R_j (j = 1..21), ``theta_j = angle(Q_j^T R_j)`` in radians (the geodesic distance on SO(3),
    in [0, pi]; equal to ``2 arccos |<q_j, r_j>|`` for unit quaternions, so sign-invariant), and
    ``d(q, r) = mean_j theta_j`` (``joint_reduce="mean"``, unit: radians per joint, the default)
    or ``sum_j theta_j`` (``joint_reduce="sum"``, radians). The manifold distance of q is
    ``min_r d(q, r)`` over the reference set.

    Search: the reference is stored once as flattened rotation matrices (M, 21*9). A matrix product
    gives ``sum_j tr(Q_j^T R_j) = sum_j (1 + 2 cos theta_j)`` for all pairs of a (query chunk x
    reference chunk) block (the chordal / Frobenius distance, the matrix form of the quaternion
    dot-product trick); the ``candidates`` best references per query are kept across reference
    chunks, then re-ranked by the exact geodesic ``d`` and the minimum is returned. This is exact
    whenever the geodesic nearest neighbour is among the chordal top-``candidates`` (always when
    ``candidates >= M``); pass ``exact=True`` to :meth:`distance` for a brute-force geodesic scan.
    Cost: 2 * 189 * N_query * M flops (e.g. 57600 query frames x 1e6 poses ~ 22 TFLOP: use a GPU,
    or ``max_poses`` to subsample).
    """

    def __init__(self, reference: Any, rep: str = "auto", quat_order: str = "xyzw",
                 max_poses: int | None = None, seed: int = 0, joint_reduce: str = "mean",
                 candidates: int = 32, query_chunk: int = 1024, reference_chunk: int = 32768,
                 device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32,
                 convert_chunk: int = 65536) -> None:
        if joint_reduce not in ("mean", "sum"):
            raise ValueError(f"joint_reduce must be 'mean' or 'sum', got {joint_reduce!r}")
        if candidates < 1 or query_chunk < 1 or reference_chunk < 1:
            raise ValueError("candidates, query_chunk and reference_chunk must be >= 1")
        ref = _to_tensor(reference)
        if rep == "auto":
            rep = _detect_rep(tuple(ref.shape))
        nd = 2 if rep == "mat" else 1
        ref = ref.reshape(-1, *ref.shape[-(nd + 1):])
        m_total = ref.shape[0]
        if m_total == 0:
            raise ValueError("the reference pose set is empty")
        if max_poses is not None and m_total > max_poses:
            g = torch.Generator().manual_seed(int(seed))
            keep = torch.randperm(m_total, generator=g)[:max_poses].sort().values
            ref = ref[keep]
            self.source_indices: torch.Tensor | None = keep
        else:
            self.source_indices = None
        self.device = torch.device(device)
        self.dtype = dtype
        self.rep, self.quat_order = rep, quat_order
        self.joint_reduce = joint_reduce
        self.candidates = int(candidates)
        self.query_chunk, self.reference_chunk = int(query_chunk), int(reference_chunk)
        self.total_poses = m_total
        feats = []
        for i in range(0, ref.shape[0], convert_chunk):
            _, m = poses_to_matrices(ref[i:i + convert_chunk], rep, quat_order, dtype=torch.float64)
            feats.append(m.reshape(m.shape[0], -1).to(self.device, dtype))
        self.features = torch.cat(feats)                                # (M, 189)

    def __len__(self) -> int:
        return self.features.shape[0]

    def describe(self) -> dict[str, Any]:
        return {"kind": "nearest_neighbour_geodesic", "unit": "rad" if self.joint_reduce == "sum"
                else "rad/joint", "joint_reduce": self.joint_reduce, "reference_poses": len(self),
                "reference_total": self.total_poses, "candidates": self.candidates}

    def _reduce(self, ang: torch.Tensor) -> torch.Tensor:
        return ang.mean(-1) if self.joint_reduce == "mean" else ang.sum(-1)

    @torch.no_grad()
    def distance(self, poses: Any, rep: str = "auto", quat_order: str | None = None,
                 exact: bool = False, return_index: bool = False):
        """Per-pose manifold distances with the leading shape of ``poses`` (float64, on CPU).
        With ``return_index`` also the index of the nearest reference pose (into the stored,
        possibly subsampled, set; ``source_indices`` maps back)."""
        lead, mq = poses_to_matrices(poses, rep, quat_order or self.quat_order)
        out = torch.empty(mq.shape[0], dtype=torch.float64)
        idx_out = torch.empty(mq.shape[0], dtype=torch.long)
        m = len(self)
        for s in range(0, mq.shape[0], self.query_chunk):
            q64 = mq[s:s + self.query_chunk].to(self.device)
            if exact:
                d, i = self._exact(q64)
            else:
                d, i = self._approx(q64, m)
            out[s:s + q64.shape[0]] = d.cpu()
            idx_out[s:s + q64.shape[0]] = i.cpu()
        out, idx_out = out.reshape(lead), idx_out.reshape(lead)
        return (out, idx_out) if return_index else out

    def _approx(self, q64: torch.Tensor, m: int) -> tuple[torch.Tensor, torch.Tensor]:
        k = min(self.candidates, m)
        qf = q64.reshape(q64.shape[0], -1).to(self.dtype)
        best_v = torch.full((q64.shape[0], 0), -math.inf, device=self.device, dtype=self.dtype)
        best_i = torch.zeros((q64.shape[0], 0), device=self.device, dtype=torch.long)
        for r in range(0, m, self.reference_chunk):
            scores = qf @ self.features[r:r + self.reference_chunk].T       # (Qc, Rc)
            v, i = scores.topk(min(k, scores.shape[1]), dim=1)
            best_v, sel = torch.cat([best_v, v], 1).topk(min(k, best_v.shape[1] + v.shape[1]), dim=1)
            best_i = torch.cat([best_i, i + r], 1).gather(1, sel)
        cand = self.features[best_i].to(torch.float64).reshape(*best_i.shape, NUM_BODY_JOINTS, 3, 3)
        d = self._reduce(_pair_angles(q64, cand, shared=False))              # (Qc, k)
        dmin, j = d.min(dim=1)
        return dmin, best_i.gather(1, j[:, None])[:, 0]

    def _exact(self, q64: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        best_d = torch.full((q64.shape[0],), math.inf, dtype=torch.float64, device=self.device)
        best_i = torch.zeros(q64.shape[0], dtype=torch.long, device=self.device)
        step = max(1, self.reference_chunk // 16)
        for r in range(0, len(self), step):
            ref = self.features[r:r + step].to(torch.float64).reshape(-1, NUM_BODY_JOINTS, 3, 3)
            d, i = self._reduce(_pair_angles(q64, ref, shared=True)).min(dim=1)
            better = d < best_d
            best_d = torch.where(better, d, best_d)
            best_i = torch.where(better, i + r, best_i)
        return best_d, best_i


class NrdfAdapter:
    """ARD through a user-provided pose-distance model (e.g. a pretrained NRDF, non-commercial and
    not shipped here): a Python callable, the path of a TorchScript file (``torch.jit.load``), or
    of a ``.pt2`` ``torch.export`` archive (``torch.export.load(...).module()``).

    The model receives a float32 tensor of ``batch_size`` poses or fewer in ``input_rep``:
    ``"quat"`` (N, 21, 4) in ``quat_order`` (default ``"wxyz"``, as NRDF's pytorch3d transforms),
    ``"mat"`` (N, 21, 3, 3), or ``"aa"`` (N, 63); it must return N distances ((N,) or (N, 1), or a
    tuple/list whose first item is that). Its distances are returned as they are (unit: the model's).
    """

    def __init__(self, model: str | os.PathLike | Callable[[torch.Tensor], Any],
                 input_rep: str = "quat", quat_order: str = "wxyz", batch_size: int = 4096,
                 device: str | torch.device = "cpu") -> None:
        if input_rep not in ("quat", "mat", "aa"):
            raise ValueError(f"input_rep must be 'quat', 'mat' or 'aa', got {input_rep!r}")
        if quat_order not in ("xyzw", "wxyz"):
            raise ValueError(f"quat_order must be 'xyzw' or 'wxyz', got {quat_order!r}")
        self.device = torch.device(device)
        if isinstance(model, (str, os.PathLike)):
            path = Path(model)
            if not path.is_file():
                raise FileNotFoundError(
                    f"NRDF/pose-distance model not found: {path} (NRDF is non-commercial and not "
                    f"shipped with primal; obtain it yourself, export it to TorchScript and pass "
                    f"its path, or use the licence-free PoseManifold)")
            if path.suffix == ".pt2":                                    # torch.export archive
                self.model: Callable[[torch.Tensor], Any] = torch.export.load(str(path)).module()
            else:                                                         # TorchScript
                self.model = torch.jit.load(str(path), map_location=self.device)
            self.source = str(path)
        elif callable(model):
            self.model = model
            self.source = getattr(model, "__name__", type(model).__name__)
        else:
            raise TypeError(f"model must be a path or a callable, got {type(model).__name__}")
        if hasattr(self.model, "eval"):
            try:
                self.model.eval()
            except (NotImplementedError, RuntimeError):  # exported modules refuse eval()
                pass
        self.input_rep, self.quat_order, self.batch_size = input_rep, quat_order, int(batch_size)

    def describe(self) -> dict[str, Any]:
        return {"kind": "nrdf_adapter", "source": self.source, "input_rep": self.input_rep,
                "quat_order": self.quat_order}

    def _encode(self, m: torch.Tensor) -> torch.Tensor:
        if self.input_rep == "mat":
            return m
        if self.input_rep == "aa":
            return roma.rotmat_to_rotvec(m).reshape(m.shape[0], -1)
        q = roma.rotmat_to_unitquat(m)                                   # xyzw
        return q if self.quat_order == "xyzw" else q[..., [3, 0, 1, 2]]

    @torch.no_grad()
    def distance(self, poses: Any, rep: str = "auto", quat_order: str = "xyzw") -> torch.Tensor:
        """Per-pose model distances with the leading shape of ``poses`` (float64, CPU).
        ``rep``/``quat_order`` describe the INPUT poses (default XYZW quaternions if 4-d)."""
        lead, m = poses_to_matrices(poses, rep, quat_order)
        outs = []
        for s in range(0, m.shape[0], self.batch_size):
            x = self._encode(m[s:s + self.batch_size]).to(self.device, torch.float32)
            y = self.model(x)
            if isinstance(y, (tuple, list)):
                y = y[0]
            y = _to_tensor(y).reshape(-1)
            if y.shape[0] != x.shape[0]:
                raise ValueError(f"pose-distance model returned {y.shape[0]} values for {x.shape[0]} poses")
            outs.append(y.to("cpu", torch.float64))
        return torch.cat(outs).reshape(lead)


def ard(poses: Any, pose_distance: PoseDistance, rep: str = "auto") -> MetricResult:
    """Average realism distance: per-frame distances to the pose manifold (``pose_distance`` is a
    :class:`PoseManifold` or :class:`NrdfAdapter`), averaged over frames per sequence, then over
    sequences. ``poses``: (B, T, 21, rep), (T, 21, rep), or a list of (T_i, 21, rep).
    ``frames``: (B, T) per-frame distances."""
    if _is_ragged(poses):
        return _result(torch.cat([ard(p, pose_distance, rep).values for p in poses]))
    d = pose_distance.distance(poses, rep=rep).to(torch.float64)
    if d.dim() == 0:
        d = d.reshape(1, 1)
    elif d.dim() == 1:
        d = d.unsqueeze(0)
    elif d.dim() != 2:
        raise ValueError(f"poses must have leading dims (B, T) or (T,), got distances of shape {tuple(d.shape)}")
    return _result(d.mean(dim=1), d)


# ----------------------------------------------------------------------------------------------
# summary
# ----------------------------------------------------------------------------------------------

def summarize(joints: Any, cfg: MetricConfig | None = None, *, poses: Any = None,
              pose_distance: PoseDistance | None = None, per_sequence: bool = False) -> dict[str, Any]:
    """ASR, ASR (GMD variant), ANCR, and ARD when ``pose_distance`` and ``poses`` are given, with
    the configuration that produced them (``"config"``, and ``"ard_model"`` for ARD)."""
    cfg = cfg or MetricConfig()
    res = {"asr": asr(joints, cfg), "asr_gmd": asr_gmd(joints, cfg), "ancr": ancr(joints, cfg)}
    if (poses is None) != (pose_distance is None):
        raise ValueError("ARD needs both poses and pose_distance (or neither)")
    if pose_distance is not None:
        res["ard"] = ard(poses, pose_distance)
    out: dict[str, Any] = {k: v.mean for k, v in res.items()}
    if per_sequence:
        out.update({f"{k}_per_sequence": v.values.tolist() for k, v in res.items()})
    out["num_sequences"] = int(res["asr"].values.numel())
    if not _is_ragged(joints):
        out["num_frames"] = int(_joint_batch(joints).shape[1])
    out["config"] = cfg.to_dict()
    if pose_distance is not None:
        out["ard_model"] = pose_distance.describe() if hasattr(pose_distance, "describe") else \
            type(pose_distance).__name__
    return out

