"""Evaluation protocols (docs/evaluation.md): realism (Tab. 1), responsiveness to impulses (Tab. 2), CBG control.

Every protocol follows the same steps, batched (a protocol is a few ``generate`` calls of up to
``batch_size`` sequences per model):

1. Initial states (:func:`select_initial_states`): each sequence of a test subset is cut into
   non-overlapping chunks of ``chunk_frames`` frames (starts 0, L, 2L, ...; a partial tail is
   dropped). When a subset holds more chunks than asked, ``count`` of them are chosen (seeded
   random, or the first ones); when it holds fewer, all of them are used and the shortfall is
   recorded (``requested`` / ``available`` / ``selected`` per subset): the embedded synthetic data
   are small.
2. Betas ~ N(0, betas_std^2 I), one draw per initial state (seeded), shared by all models and by
   every condition (impulse, direction, speed) of that state.
3. Per model: its first ``generator.required_frames`` frames of each chunk (2 for PRIMAL, history
   + 1 for the DiP/DART-style baselines) -> ``generator.generate(..., num_frames)``. Impulses go
   through ``impulse=`` (the baselines apply them to all their history frames themselves); CBG
   targets through ``guidance_schedule=GuidanceTarget(velocity, facing)`` in world m/s. The noise
   generator is re-seeded with ``seed`` for every model, so a model's numbers do not depend on
   which other models were evaluated.
4. Metrics of :mod:`primal.eval.metrics` per sequence (ASR, ASR GMD variant, ANCR, ARD; CBG adds
   velocity and facing errors from ``MetricConfig.control_start_frame``), their means overall and
   per group (subset / impulse / speed / direction).
5. Ground truth: the same metrics on the same real chunks (their first ``num_frames`` frames, or the
   whole chunk when ``chunk_frames < num_frames``; the sequences' own betas), so every table shows
   what real data score. For CBG the real motion has
   no goal, so its control errors are not defined (None).

ARD defaults to :class:`~primal.eval.metrics.PoseManifold` over training poses (the licence-free
nearest-pose geodesic distance, rad/joint): NOT the paper's NRDF unit (see :func:`ard_unit`).

CBG directions are relative to each initial state's facing (from its hips, frame 0), rotated
about +Y: 0 = forward, 90 = the body's left, 180 = backwards, 270 = its right. The goal velocity is
``speed * direction`` (y = 0) and, with ``facing``, the facing goal is that direction.
"""
from __future__ import annotations

import json

import math
import time
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from primal.body.rotations import aa_to_mat
from primal.body.skeleton import NUM_BETAS
from primal.data.store import MotionStore
from primal.rollout.guidance import W_FACING, W_MOVE
from primal.eval.metrics import (MetricConfig, NrdfAdapter, PoseManifold, ancr, ard, asr, asr_gmd,
                                 facing_directions, facing_error, velocity_error)

PROTOCOLS = ("realism", "impulses", "cbg")
GROUND_TRUTH = "ground_truth"
REALISM_METRICS = ("asr", "asr_gmd", "ancr", "ard")
CONTROL_METRICS = ("velocity_error", "facing_error_deg")


# ----------------------------------------------------------------------------------------------
# settings and models
# ----------------------------------------------------------------------------------------------

@dataclass
class ProtocolSettings:
    """Sizes and switches of one protocol run (the pipeline fills them from ``conf/eval``)."""

    protocol: str
    subsets: dict[str, int]
    num_frames: int
    chunk_frames: int | None = None      # None: = num_frames
    seed: int = 0
    batch_size: int = 256
    betas_std: float = 1.0
    num_betas: int = NUM_BETAS
    selection: str = "random"            # random | first
    gt_floor: str = "none"               # none | initial | min
    device: str = "cpu"
    # impulses
    impulse_names: list[str] = field(default_factory=list)
    # cbg
    directions_deg: list[float] = field(default_factory=lambda: [0.0, 90.0, 180.0, 270.0])
    speeds: list[float] = field(default_factory=lambda: [1.0, 4.0])
    facing: bool = True
    w_move: float = W_MOVE
    w_facing: float = W_FACING
    horizontal: bool = False
    guidance_mode: str = "gradient"      # gradient (docs/control.md, the release) | projection
    max_dv: float = 1.0                  # projection: m/s of speed change per segment at most
    max_turn_deg: float = 45.0           # projection: degrees of turn per segment at most
    guidance_final: bool = True          # projection: also correct the sampler's last estimate
    unguided_reference: bool = True

    def __post_init__(self) -> None:
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"unknown protocol {self.protocol!r}; known: {', '.join(PROTOCOLS)}")
        if self.selection not in ("random", "first"):
            raise ValueError(f"selection must be 'random' or 'first', got {self.selection!r}")
        if self.gt_floor not in ("none", "initial", "min"):
            raise ValueError(f"gt_floor must be 'none', 'initial' or 'min', got {self.gt_floor!r}")
        if self.num_frames < 2:
            raise ValueError(f"num_frames must be >= 2, got {self.num_frames}")
        if self.batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {self.batch_size}")
        self.subsets = {str(k): int(v) for k, v in dict(self.subsets).items()}

    @property
    def chunk(self) -> int:
        return int(self.chunk_frames or self.num_frames)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["chunk_frames"] = self.chunk
        if self.protocol != "impulses":
            d.pop("impulse_names")
        if self.protocol != "cbg":
            for k in ("directions_deg", "speeds", "facing", "w_move", "w_facing", "horizontal",
                      "guidance_mode", "max_dv", "max_turn_deg", "guidance_final", "unguided_reference"):
                d.pop(k)
        return d


@dataclass
class EvalModel:
    """A generator under evaluation: anything with ``.generate(...)`` and ``required_frames``."""

    name: str
    generator: Any
    checkpoint: str = ""

    @property
    def required_frames(self) -> int:
        return int(getattr(self.generator, "required_frames", 2))

    @property
    def num_steps(self) -> int | None:
        cfg = getattr(self.generator, "cfg", None)
        steps = getattr(cfg, "num_steps", None) if cfg is not None else None
        return int(steps) if steps is not None else getattr(self.generator, "num_steps", None)


def checkpoint_path(model_dir: str | Path, name: str) -> Path:
    """Where model ``name``'s checkpoint lives: ``<model_dir>/<name>/model.ckpt``."""
    return Path(model_dir) / name / "model.ckpt"


def load_models(names: Sequence[str], model_dir: str | Path, device: str = "cpu", num_steps: int | None = None,
                model_num_steps: Mapping[str, int | None] | None = None, spacing: str = "trailing",
                ema: bool = True, rollout_overrides: Mapping[str, Any] | None = None,
                skip_missing: bool = True) -> tuple[list[EvalModel], dict[str, str]]:
    """Load the generators of ``names`` (those whose checkpoint exists) -> (models, skipped {name: why}).

    ``num_steps`` applies to every model unless ``model_num_steps`` names it (``None`` there: the
    model's own full schedule, e.g. the 10-step baselines)."""
    from primal.rollout.factory import load_generator

    models, skipped = [], {}
    per_model = dict(model_num_steps or {})
    for name in names:
        ckpt = checkpoint_path(model_dir, name)
        if not ckpt.is_file():
            if not skip_missing:
                raise FileNotFoundError(f"{ckpt}: checkpoint of model {name!r} not found "
                                        f"(train it with `dvc repro pretrain@{name}`)")
            skipped[name] = f"{ckpt} not found"
            continue
        steps = per_model[name] if name in per_model else num_steps
        gen = load_generator(str(ckpt), device, num_steps=steps, ema=ema, spacing=spacing,
                             **dict(rollout_overrides or {}))
        models.append(EvalModel(name, gen, str(ckpt)))
    return models, skipped


# ----------------------------------------------------------------------------------------------
# initial states
# ----------------------------------------------------------------------------------------------

@dataclass
class InitialStates:
    """N real chunks of the test split: params, FK joints and own betas, plus where they came from."""

    transl: np.ndarray          # (N, L, 3) world, Y-up
    pose: np.ndarray            # (N, L, 22, 3) axis-angle (root, then 21 body joints)
    joints: np.ndarray          # (N, L, 22, 3) FK joints of those params
    betas: np.ndarray           # (N, 16) the sequences' own betas (ground-truth rows)
    subsets: list[str]
    names: list[str]
    starts: list[int]
    chunk_frames: int
    counts: dict[str, dict[str, int]]

    def __len__(self) -> int:
        return len(self.names)

    def init_frames(self, frames: int, device: str | torch.device = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
        """The first ``frames`` frames of every chunk: transl (N, H, 3), rotmats (N, H, 22, 3, 3)."""
        if frames > self.chunk_frames:
            raise ValueError(f"a generator needs {frames} initial frames, but chunks have {self.chunk_frames}")
        transl = torch.from_numpy(np.ascontiguousarray(self.transl[:, :frames])).float().to(device)
        rot = aa_to_mat(torch.from_numpy(np.ascontiguousarray(self.pose[:, :frames])).float()).to(device)
        return transl, rot

    def facing(self) -> np.ndarray:
        """(N, 2) unit ground facing (x, z) of frame 0 of every chunk, from the hips."""
        return facing_directions(torch.from_numpy(self.joints[:, :1].astype(np.float64)))[:, 0].numpy()


def _chunk_starts(length: int, chunk: int) -> range:
    return range(0, length - chunk + 1, chunk)


def select_initial_states(store: MotionStore, subsets: Mapping[str, int], chunk_frames: int, seed: int = 0,
                          selection: str = "random") -> InitialStates:
    """Initial states from non-overlapping chunks of ``chunk_frames`` frames per test subset.

    ``subsets``: {subset: count}, in the order the states are returned. A subset with fewer chunks
    than asked gives all it has (recorded in ``counts``); ``selection='random'`` draws ``count``
    chunks without replacement with a generator seeded by (seed, subset name), ``'first'`` takes
    the first ones in store order. Raises ``ValueError`` when no subset yields any chunk."""
    if chunk_frames < 2:
        raise ValueError(f"chunk_frames must be >= 2, got {chunk_frames}")
    store_subsets = list(store.meta["subsets"])
    lengths = store.lengths
    picks: list[tuple[str, int, int]] = []
    counts: dict[str, dict[str, int]] = {}
    for subset, want in subsets.items():
        want = int(want)
        chunks = [(i, s) for i, sub in enumerate(store_subsets) if sub == subset
                  for s in _chunk_starts(int(lengths[i]), chunk_frames)]
        if want >= len(chunks):
            chosen = chunks
        elif selection == "first":
            chosen = chunks[:want]
        else:
            rng = np.random.default_rng([int(seed), zlib.crc32(subset.encode())])
            chosen = [chunks[k] for k in np.sort(rng.choice(len(chunks), size=want, replace=False))]
        counts[subset] = {"requested": want, "available": len(chunks), "selected": len(chosen)}
        picks.extend((subset, i, s) for i, s in chosen)
    if not picks:
        raise ValueError(f"{store.root}: no chunk of {chunk_frames} frames in subsets {list(subsets)} "
                         f"(the split holds {sorted(set(store_subsets))}; shorten chunk_frames or add data)")
    off = store.offsets
    take = lambda arr, i, s: np.asarray(arr[int(off[i]) + s: int(off[i]) + s + chunk_frames])  # noqa: E731
    return InitialStates(
        transl=np.stack([take(store.transl, i, s) for _, i, s in picks]).astype(np.float32),
        pose=np.stack([take(store.pose, i, s) for _, i, s in picks]).astype(np.float32),
        joints=np.stack([take(store.joints, i, s) for _, i, s in picks]).astype(np.float32),
        betas=np.stack([np.asarray(store.betas[i]) for _, i, _ in picks]).astype(np.float32),
        subsets=[sub for sub, _, _ in picks], names=[store.meta["names"][i] for _, i, _ in picks],
        starts=[int(s) for _, _, s in picks], chunk_frames=int(chunk_frames), counts=counts)


def random_betas(n: int, num_betas: int, std: float = 1.0, seed: int = 0) -> torch.Tensor:
    """(n, num_betas) betas ~ N(0, std^2 I) from a generator seeded with ``seed``."""
    g = torch.Generator().manual_seed(int(seed))
    return torch.randn(n, num_betas, generator=g) * float(std)


# ----------------------------------------------------------------------------------------------
# the pose distance for ARD
# ----------------------------------------------------------------------------------------------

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


# ----------------------------------------------------------------------------------------------
# scoring
# ----------------------------------------------------------------------------------------------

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


def _mean(x) -> float | None:
    x = np.asarray(x, np.float64)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else None


def _summary(values: Mapping[str, np.ndarray], groups: Mapping[str, Sequence[Any]] | None = None) -> dict[str, Any]:
    """Means of the finite per-sequence values, overall and per group ({group_name: per-sequence
    labels}); ``non_finite`` counts the sequences that had a NaN or inf value."""
    n = len(next(iter(values.values())))
    out: dict[str, Any] = {k: _mean(v) for k, v in values.items()}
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
            sub[lab] = {**{k: _mean(np.asarray(v)[m]) for k, v in values.items()}, "num_sequences": int(m.sum())}
        out[f"by_{gname}"] = sub
    return out


# ----------------------------------------------------------------------------------------------
# generation
# ----------------------------------------------------------------------------------------------

@dataclass
class Generated:
    joints: torch.Tensor        # (B, T, 22, 3) CPU float32
    poses: torch.Tensor         # (B, T, 21, 3, 3) or (B, T, 21, 3) CPU float32, body joints 1..21
    seconds: float


def _body_poses(rotations: torch.Tensor) -> torch.Tensor:
    """Generator rotations (B, T, 22, 3, 3) or (B, T, 22, 3) -> the 21 body joints."""
    return rotations[:, :, 1:]


def generate_batched(model: EvalModel, states: InitialStates, index: np.ndarray, betas: torch.Tensor,
                     num_frames: int, settings: ProtocolSettings, generator: torch.Generator,
                     impulse=None, guidance=None) -> Generated:
    """Roll out ``model`` from the initial states ``index`` (with ``betas[index]``) in batches.

    ``guidance``: None or a callable ``(positions) -> GuidanceTarget`` given the positions in
    ``index`` of the rows of a batch (e.g. CBG condition numbers)."""
    dev = torch.device(settings.device)
    h = model.required_frames
    transl_all, rot_all = states.init_frames(h)
    joints, poses = [], []
    t0 = time.perf_counter()
    for s in range(0, len(index), settings.batch_size):
        rows = index[s:s + settings.batch_size]
        rid = torch.as_tensor(rows, dtype=torch.long)
        kwargs = {}
        if impulse is not None:
            kwargs["impulse"] = impulse
        if guidance is not None:
            kwargs["guidance_schedule"] = guidance(np.arange(s, s + len(rows)))
        res = model.generator.generate(transl_all[rid].to(dev), rot_all[rid].to(dev), betas[rid].to(dev),
                                       num_frames, generator, **kwargs)
        joints.append(res.joints.detach().float().cpu())
        poses.append(_body_poses(res.rotations.detach().float().cpu()))
    if dev.type == "cuda":
        torch.cuda.synchronize(dev)
    return Generated(torch.cat(joints), torch.cat(poses), time.perf_counter() - t0)


def _new_generator(settings: ProtocolSettings) -> torch.Generator:
    return torch.Generator(device=settings.device).manual_seed(int(settings.seed))


def _ground_truth(states: InitialStates, num_frames: int, floor: str) -> tuple[torch.Tensor, torch.Tensor]:
    """Real joints (N, T, 22, 3) and body poses (N, T, 21, 3) of the first ``num_frames`` frames
    (the whole chunk when chunks are shorter than the generated motions)."""
    j = states.joints[:, :num_frames].astype(np.float64).copy()
    if floor == "initial":
        j[..., 1] += (0.01 - j[:, :2, :, 1].reshape(len(j), -1).min(1))[:, None, None]
    elif floor == "min":
        j[..., 1] -= j[..., 1].reshape(len(j), -1).min(1)[:, None, None]
    return torch.from_numpy(j), torch.from_numpy(states.pose[:, :num_frames, 1:].astype(np.float64))


# ----------------------------------------------------------------------------------------------
# results
# ----------------------------------------------------------------------------------------------

@dataclass
class ProtocolResult:
    """``metrics``: JSON-ready summary (per row: means overall and per group, counts; the metric
    and protocol settings). ``per_sequence``: one dict per (row, sequence). ``traces``: per row,
    per-frame curves for figures (see :func:`traces`)."""

    metrics: dict[str, Any]
    per_sequence: list[dict[str, Any]]
    traces: dict[str, dict[str, np.ndarray]]


def _rows(row: str, info: Mapping[str, Sequence[Any]], values: Mapping[str, np.ndarray],
          variant: str | None = None) -> list[dict[str, Any]]:
    n = len(next(iter(values.values())))
    out = []
    for k in range(n):
        r: dict[str, Any] = {"row": row}
        if variant is not None:
            r["variant"] = variant
        r.update({key: vals[k] for key, vals in info.items()})
        r.update({key: (None if not np.isfinite(v[k]) else float(v[k])) for key, v in values.items()})
        out.append(r)
    return out


def _header(settings: ProtocolSettings, states: InitialStates, cfg: MetricConfig, pose_distance,
            models: Sequence[EvalModel], skipped: Mapping[str, str] | None) -> dict[str, Any]:
    return {"protocol": settings.protocol, "num_frames": settings.num_frames, "seed": settings.seed,
            "initial_states": {"chunk_frames": states.chunk_frames, "total": len(states),
                               "subsets": states.counts, "selection": settings.selection},
            "settings": settings.to_dict(), "metric_config": cfg.to_dict(),
            "ard_model": describe_pose_distance(pose_distance) if pose_distance is not None else None,
            "models": {}, "skipped": dict(skipped or {}),
            "order": [m.name for m in models]}


def _model_info(model: EvalModel, gen: Generated, n_seq: int, num_frames: int) -> dict[str, Any]:
    return {"checkpoint": model.checkpoint, "required_frames": model.required_frames,
            "num_steps": model.num_steps, "generate_s": gen.seconds,
            "frames_per_s": n_seq * num_frames / max(gen.seconds, 1e-9)}


def _check(models: Sequence[EvalModel], states: InitialStates, settings: ProtocolSettings) -> None:
    for m in models:
        if m.required_frames > states.chunk_frames:
            raise ValueError(f"model {m.name!r} needs {m.required_frames} initial frames; chunks have "
                             f"{states.chunk_frames}")


# ----------------------------------------------------------------------------------------------
# the protocols
# ----------------------------------------------------------------------------------------------

def run_realism(models: Sequence[EvalModel], states: InitialStates, settings: ProtocolSettings,
                cfg: MetricConfig, pose_distance=None, skipped: Mapping[str, str] | None = None) -> ProtocolResult:
    """Tab. 1: every initial state, random betas, ``num_frames`` frames; groups by subset."""
    _check(models, states, settings)
    n, t = len(states), settings.num_frames
    betas = random_betas(n, settings.num_betas, settings.betas_std, settings.seed)
    info = {"subset": states.subsets, "sequence": states.names, "start": states.starts}
    metrics = _header(settings, states, cfg, pose_distance, models, skipped)
    rows, curves = [], {}
    index = np.arange(n)
    for m in models:
        gen = generate_batched(m, states, index, betas, t, settings, _new_generator(settings))
        vals = score_realism(gen.joints, gen.poses, cfg, pose_distance)
        metrics["models"][m.name] = {**_summary(vals, {"subset": states.subsets}), **_model_info(m, gen, n, t)}
        rows += _rows(m.name, info, vals)
        curves[m.name] = traces(gen.joints, cfg)
    gj, gp = _ground_truth(states, t, settings.gt_floor)
    vals = score_realism(gj, gp, cfg, pose_distance)
    metrics[GROUND_TRUTH] = {**_summary(vals, {"subset": states.subsets}), "num_frames": int(gj.shape[1])}
    rows += _rows(GROUND_TRUTH, info, vals)
    curves[GROUND_TRUTH] = traces(gj, cfg)
    return ProtocolResult(metrics, rows, curves)


def run_impulses(models: Sequence[EvalModel], states: InitialStates, settings: ProtocolSettings,
                 cfg: MetricConfig, impulses: Mapping[str, Any], pose_distance=None,
                 skipped: Mapping[str, str] | None = None) -> ProtocolResult:
    """Tab. 2: every (impulse, initial state) pair, ``num_frames`` frames; groups by impulse.
    One batch per impulse (the same impulse for every sequence of a ``generate`` call)."""
    _check(models, states, settings)
    names = list(settings.impulse_names) or list(impulses)
    missing = [k for k in names if k not in impulses]
    if missing:
        raise ValueError(f"unknown impulses {missing}; defined: {sorted(impulses)}")
    n, t = len(states), settings.num_frames
    betas = random_betas(n, settings.num_betas, settings.betas_std, settings.seed)
    labels = [k for k in names for _ in range(n)]
    info = {"impulse": labels, "subset": states.subsets * len(names), "sequence": states.names * len(names),
            "start": states.starts * len(names)}
    metrics = _header(settings, states, cfg, pose_distance, models, skipped)
    metrics["impulses"] = names
    rows, curves = [], {}
    index = np.arange(n)
    for m in models:
        g = _new_generator(settings)
        gens = [generate_batched(m, states, index, betas, t, settings, g, impulse=impulses[k]) for k in names]
        joints = torch.cat([x.joints for x in gens])
        vals = score_realism(joints, torch.cat([x.poses for x in gens]), cfg, pose_distance)
        gen = Generated(joints, torch.empty(0), sum(x.seconds for x in gens))
        metrics["models"][m.name] = {**_summary(vals, {"impulse": labels}), **_model_info(m, gen, len(labels), t)}
        rows += _rows(m.name, info, vals)
        curves[m.name] = traces(joints, cfg)
    gj, gp = _ground_truth(states, t, settings.gt_floor)
    vals = score_realism(gj, gp, cfg, pose_distance)
    metrics[GROUND_TRUTH] = {**_summary(vals), "num_frames": int(gj.shape[1])}
    rows += _rows(GROUND_TRUTH, {"impulse": ["none"] * n, "subset": states.subsets, "sequence": states.names,
                                 "start": states.starts}, vals)
    curves[GROUND_TRUTH] = traces(gj, cfg)
    return ProtocolResult(metrics, rows, curves)


def cbg_goals(states: InitialStates, directions_deg: Sequence[float], speeds: Sequence[float]) -> dict[str, np.ndarray]:
    """The CBG conditions, direction-major then speed then state: for each row the state index,
    direction (deg), speed (m/s), the unit world ground direction (x, z) and the goal velocity (x, z)."""
    face = states.facing()                                                 # (N, 2)
    n = len(states)
    st, dd, ss = [], [], []
    for d in directions_deg:
        for s in speeds:
            st.append(np.arange(n))
            dd.append(np.full(n, float(d)))
            ss.append(np.full(n, float(s)))
    st, dd, ss = np.concatenate(st), np.concatenate(dd), np.concatenate(ss)
    a = np.deg2rad(dd)
    fx, fz = face[st, 0], face[st, 1]
    # rotation about +Y by a: (x, z) -> (x cos a + z sin a, -x sin a + z cos a); forward z -> left x at 90
    direction = np.stack([fx * np.cos(a) + fz * np.sin(a), -fx * np.sin(a) + fz * np.cos(a)], -1)
    return {"state": st, "direction_deg": dd, "speed": ss, "direction": direction,
            "velocity": direction * ss[:, None]}


def _control_errors(joints: torch.Tensor, goals: Mapping[str, np.ndarray], cfg: MetricConfig) -> dict[str, np.ndarray]:
    ve = velocity_error(joints, torch.from_numpy(goals["velocity"]), cfg=cfg).values.numpy()
    fe = facing_error(joints, torch.from_numpy(goals["direction"]), cfg=cfg, mode="angle").values.numpy()
    return {"velocity_error": ve, "facing_error_deg": np.rad2deg(fe)}


def run_cbg(models: Sequence[EvalModel], states: InitialStates, settings: ProtocolSettings, cfg: MetricConfig,
            pose_distance=None, skipped: Mapping[str, str] | None = None) -> ProtocolResult:
    """CBG: every (direction, speed, initial state), ``num_frames`` frames, errors from
    ``cfg.control_start_frame``; groups by speed and direction. With ``unguided_reference`` each
    model also rolls out every state once without guidance, scored against all the goals. A model
    whose generator raises ``NotImplementedError`` for guidance is listed under ``unsupported``, one
    whose guided rollout runs away (``RolloutError``) under ``diverged``, with the error."""
    from primal.rollout.generator import RolloutError
    from primal.rollout.guidance import GuidanceTarget

    _check(models, states, settings)
    if settings.num_frames < cfg.control_start_frame + 2:
        raise ValueError(f"cbg needs num_frames >= control_start_frame + 2 = {cfg.control_start_frame + 2}, "
                         f"got {settings.num_frames}")
    n, t = len(states), settings.num_frames
    betas = random_betas(n, settings.num_betas, settings.betas_std, settings.seed)
    goals = cbg_goals(states, settings.directions_deg, settings.speeds)
    st = goals["state"]
    vel3 = np.stack([goals["velocity"][:, 0], np.zeros(len(st)), goals["velocity"][:, 1]], -1)
    dir3 = np.stack([goals["direction"][:, 0], np.zeros(len(st)), goals["direction"][:, 1]], -1)
    dev = torch.device(settings.device)

    def guidance(rows: np.ndarray) -> GuidanceTarget:
        return GuidanceTarget(velocity=torch.from_numpy(vel3[rows]).float().to(dev),
                              facing=torch.from_numpy(dir3[rows]).float().to(dev) if settings.facing else None,
                              w_move=settings.w_move, w_facing=settings.w_facing, horizontal=settings.horizontal,
                              mode=settings.guidance_mode, max_dv=settings.max_dv,
                              max_turn_deg=settings.max_turn_deg, final=settings.guidance_final)

    speed_lab = [f"{s:g}" for s in goals["speed"]]
    dir_lab = [f"{d:g}" for d in goals["direction_deg"]]
    groups = {"speed": speed_lab, "direction": dir_lab}
    info = {"direction_deg": goals["direction_deg"].tolist(), "speed": goals["speed"].tolist(),
            "subset": [states.subsets[i] for i in st], "sequence": [states.names[i] for i in st],
            "start": [states.starts[i] for i in st]}
    metrics = _header(settings, states, cfg, pose_distance, models, skipped)
    metrics["conditions"] = {"directions_deg": list(settings.directions_deg), "speeds": list(settings.speeds),
                             "start_frame": cfg.control_start_frame, "relative_to": "initial facing"}
    metrics["unguided"], metrics["unsupported"], metrics["diverged"] = {}, {}, {}
    rows, curves = [], {}
    for m in models:
        try:
            gen = generate_batched(m, states, st, betas, t, settings, _new_generator(settings), guidance=guidance)
        except NotImplementedError as err:  # e.g. the DART-style baseline: latent diffusion, no CBG
            metrics["unsupported"][m.name] = str(err)
            continue
        except RolloutError as err:  # guidance too strong for this checkpoint: reported, not fatal
            metrics["diverged"][m.name] = str(err)
            gen = None
        if gen is not None:
            vals = {**score_realism(gen.joints, gen.poses, cfg, pose_distance),
                    **_control_errors(gen.joints, goals, cfg)}
            metrics["models"][m.name] = {**_summary(vals, groups), **_model_info(m, gen, len(st), t)}
            rows += _rows(m.name, info, vals, "guided")
            curves[m.name] = {**traces(gen.joints, cfg), **_speed_by_goal(gen.joints, goals["speed"], cfg)}
        if settings.unguided_reference:
            ref = generate_batched(m, states, np.arange(n), betas, t, settings, _new_generator(settings))
            rv = score_realism(ref.joints, ref.poses, cfg, pose_distance)
            ce = _control_errors(ref.joints[torch.as_tensor(st)], goals, cfg)
            summ = _summary(ce, groups)
            summ.update({k: _mean(v) for k, v in rv.items()})
            metrics["unguided"][m.name] = {**summ, **_model_info(m, ref, n, t)}
            rows += _rows(m.name, info, {**{k: v[st] for k, v in rv.items()}, **ce}, "unguided")
    gj, gp = _ground_truth(states, t, settings.gt_floor)
    vals = score_realism(gj, gp, cfg, pose_distance)
    metrics[GROUND_TRUTH] = {**_summary(vals), **{k: None for k in CONTROL_METRICS}, "num_frames": int(gj.shape[1]),
                             "note": "real motion has no goal: control errors are not defined"}
    rows += _rows(GROUND_TRUTH, {"direction_deg": [None] * n, "speed": [None] * n, "subset": states.subsets,
                                 "sequence": states.names, "start": states.starts}, vals, "real")
    curves[GROUND_TRUTH] = traces(gj, cfg)
    return ProtocolResult(metrics, rows, curves)


def _speed_by_goal(joints: torch.Tensor, speeds: np.ndarray, cfg: MetricConfig) -> dict[str, np.ndarray]:
    """Mean pelvis speed curve (T,) per goal speed: {'speed@<s>': curve}."""
    out = {}
    for s in dict.fromkeys(speeds.tolist()):
        m = torch.as_tensor(speeds == s)
        out[f"speed@{s:g}"] = traces(joints[m], cfg)["speed"]
    return out


def run_protocol(models: Sequence[EvalModel], states: InitialStates, settings: ProtocolSettings,
                 cfg: MetricConfig, pose_distance=None, impulses: Mapping[str, Any] | None = None,
                 skipped: Mapping[str, str] | None = None) -> ProtocolResult:
    """Dispatch on ``settings.protocol``."""
    if settings.protocol == "realism":
        return run_realism(models, states, settings, cfg, pose_distance, skipped)
    if settings.protocol == "impulses":
        if impulses is None:
            raise ValueError("the impulses protocol needs the impulse definitions (load_impulses)")
        return run_impulses(models, states, settings, cfg, impulses, pose_distance, skipped)
    return run_cbg(models, states, settings, cfg, pose_distance, skipped)


def traces_table(curves: Mapping[str, Mapping[str, np.ndarray]]):
    """Wide per-frame table for `dvc plots`: frame, then ``<row>/<curve>`` columns (1-D curves)."""
    import pandas as pd

    cols: dict[str, np.ndarray] = {}
    for row, cs in curves.items():
        for k, v in cs.items():
            v = np.asarray(v)
            if v.ndim == 1:
                cols[f"{row}/{k}"] = v
    length = max((len(v) for v in cols.values()), default=0)
    df = pd.DataFrame({"frame": np.arange(length)})
    for k, v in cols.items():
        df[k] = np.pad(v.astype(np.float64), (0, length - len(v)), constant_values=np.nan)
    return df


# the per-model parts of a protocol's metrics, merged by :func:`merge_metrics`
PER_MODEL_KEYS = ("models", "unguided", "diverged", "unsupported", "skipped")
# what every part of one protocol must share (the same states, settings and ground truth)
SHARED_KEYS = ("protocol", "num_frames", "seed", "initial_states", "settings", "metric_config", "ground_truth")


def merge_metrics(parts: Sequence[Mapping[str, Any]], order: Sequence[str]) -> dict[str, Any]:
    """One protocol's metrics from per-model runs (each ``run_protocol`` on one model): the
    per-model entries united, models in ``order``; raises when the parts disagree on what they share."""
    if not parts:
        raise ValueError("no evaluation parts to merge")
    out = {k: v for k, v in parts[0].items() if k not in PER_MODEL_KEYS and k != "order"}
    for i, p in enumerate(parts[1:], 1):
        diff = [k for k in SHARED_KEYS if json.dumps(p.get(k), sort_keys=True, default=str)
                != json.dumps(out.get(k), sort_keys=True, default=str)]
        if diff:
            raise ValueError(f"evaluation part {i} ({', '.join(p.get('order', []))}) differs from part 0 in "
                             f"{', '.join(diff)}: re-run its evaluation")
    for key in PER_MODEL_KEYS:
        if not any(key in p for p in parts):
            continue
        merged = {}
        for p in parts:
            merged.update(p.get(key) or {})
        out[key] = {k: merged[k] for k in [*order, *merged] if k in merged}
    out["order"] = [k for k in order if k in out["models"]]
    return out


def traces_from_table(df) -> dict[str, dict[str, np.ndarray]]:
    """Inverse of :func:`traces_table` (trailing NaN padding removed)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for col in df.columns:
        if col == "frame":
            continue
        row, key = col.rsplit("/", 1)
        v = df[col].to_numpy(np.float64)
        ok = np.flatnonzero(np.isfinite(v))
        out.setdefault(row, {})[key] = v[: ok[-1] + 1] if ok.size else v[:0]
    return out


def finite_or_none(x: Any) -> Any:
    """JSON-safe: NaN/inf -> None, numpy scalars -> Python, recursively."""
    if isinstance(x, dict):
        return {k: finite_or_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite_or_none(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    return x
