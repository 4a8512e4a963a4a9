"""A protocol's results: per-sequence rows, the JSON metrics, merging per-model parts, curves tables."""
from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from primal.data.initial_states import InitialStates
from primal.eval.metrics import MetricConfig
from primal.eval.protocols.generation import Generated
from primal.eval.protocols.scoring import describe_pose_distance
from primal.eval.protocols.settings import EvalModel, ProtocolSettings


@dataclass
class ProtocolResult:
    """``metrics``: JSON-ready summary (per row: means overall and per group, counts; the metric
    and protocol settings). ``per_sequence``: one dict per (row, sequence). ``traces``: per row,
    per-frame curves for figures (see :func:`traces`)."""

    metrics: dict[str, Any]
    per_sequence: list[dict[str, Any]]
    traces: dict[str, dict[str, np.ndarray]]


def result_rows(row: str, info: Mapping[str, Sequence[Any]], values: Mapping[str, np.ndarray],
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


def metrics_header(settings: ProtocolSettings, states: InitialStates, cfg: MetricConfig, pose_distance,
            models: Sequence[EvalModel], skipped: Mapping[str, str] | None) -> dict[str, Any]:
    return {"protocol": settings.protocol, "num_frames": settings.num_frames, "seed": settings.seed,
            "initial_states": {"chunk_frames": states.chunk_frames, "total": len(states),
                               "subsets": states.counts, "selection": settings.selection},
            "settings": settings.to_dict(), "metric_config": cfg.to_dict(),
            "ard_model": describe_pose_distance(pose_distance) if pose_distance is not None else None,
            "models": {}, "skipped": dict(skipped or {}),
            "order": [m.name for m in models]}


def model_info(model: EvalModel, gen: Generated, n_seq: int, num_frames: int) -> dict[str, Any]:
    return {"checkpoint": model.checkpoint, "required_frames": model.required_frames,
            "num_steps": model.num_steps, "generate_s": gen.seconds,
            "frames_per_s": n_seq * num_frames / max(gen.seconds, 1e-9)}


def check_models(models: Sequence[EvalModel], states: InitialStates, settings: ProtocolSettings) -> None:
    for m in models:
        if m.required_frames > states.chunk_frames:
            raise ValueError(f"model {m.name!r} needs {m.required_frames} initial frames; chunks have "
                             f"{states.chunk_frames}")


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
SHARED_KEYS = ("protocol", "num_frames", "seed", "initial_states", "settings", "metric_config", "ground_truth", "runtime")


def _rounded(x: Any, digits: int = 9) -> Any:
    """``x`` with every float to ``digits`` significant digits: parts computed in separate processes
    agree only to float noise (BLAS code paths differ by ~1e-12 between processes)."""
    if isinstance(x, dict):
        return {k: _rounded(v, digits) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_rounded(v, digits) for v in x]
    return float(f"{x:.{digits}g}") if isinstance(x, float) else x


def merge_metrics(parts: Sequence[Mapping[str, Any]], order: Sequence[str]) -> dict[str, Any]:
    """One protocol's metrics from per-model runs (each ``run_protocol`` on one model): the
    per-model entries united, models in ``order``; raises when the parts disagree on what they share."""
    if not parts:
        raise ValueError("no evaluation parts to merge")
    out = {k: v for k, v in parts[0].items() if k not in PER_MODEL_KEYS and k != "order"}
    for i, p in enumerate(parts[1:], 1):
        diff = [k for k in SHARED_KEYS if json.dumps(_rounded(p.get(k)), sort_keys=True, default=str)
                != json.dumps(_rounded(out.get(k)), sort_keys=True, default=str)]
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
