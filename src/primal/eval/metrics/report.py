"""The realism metrics of joint sequences in one dict, with the settings that produced them."""
from __future__ import annotations

from typing import Any

from primal.eval.metrics.config import MetricConfig, _is_ragged, _joint_batch
from primal.eval.metrics.contact import ancr, asr, asr_gmd
from primal.eval.metrics.pose_distance import PoseDistance, ard


def realism_report(joints: Any, cfg: MetricConfig | None = None, *, poses: Any = None,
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
