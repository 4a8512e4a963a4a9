"""Pose realism: ARD through the distance of body poses to a pose manifold, the licence-free
nearest-training-pose :class:`PoseManifold` or a user's NRDF model (:class:`NrdfAdapter`)."""
from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import torch

from primal.body.rotations import aa_to_mat, mat_to_aa, mat_to_quat, quat_to_mat, sixd_to_mat
from primal.body.skeleton import NUM_BODY_JOINTS
from primal.eval.metrics.config import MetricResult, _is_ragged, _result, _to_tensor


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
        m = quat_to_mat(q)
    elif rep == "6d":
        m = sixd_to_mat(p)
    else:
        m = aa_to_mat(p)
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
            return mat_to_aa(m).reshape(m.shape[0], -1)
        q = mat_to_quat(m)                                               # xyzw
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
