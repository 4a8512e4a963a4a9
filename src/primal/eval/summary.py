"""A one-glance summary of generated motions: where they went, how fast, whether they skate."""
from __future__ import annotations

from typing import Any

import torch

from primal.eval.metrics import MetricConfig, ancr, asr
from primal.motion.layout import FPS
from primal.rollout.goals import yaw_deg


def motion_summary(joints: torch.Tensor, start_frame: int = 30) -> list[dict[str, Any]]:
    """Per sequence (joints (B, T, 22, 3), world, Y-up): the mean horizontal pelvis velocity (x, z)
    and speed in m/s from ``start_frame`` on (from 0 when shorter), the heading of that velocity in
    degrees (0 = +z, 90 = +x, as ``goal.direction``), ASR, ANCR and the lowest joint height."""
    s = start_frame if joints.shape[1] >= start_frame + 2 else 0
    pelvis = joints[:, s:, 0]
    v = (pelvis[:, -1] - pelvis[:, 0])[:, [0, 2]] * FPS / max(pelvis.shape[1] - 1, 1)
    cfg = MetricConfig()
    skate, ground = asr(joints, cfg).values, ancr(joints, cfg).values
    return [{"from_frame": s, "mean_velocity_xz_m_per_s": [float(v[i, 0]), float(v[i, 1])],
             "mean_speed_m_per_s": float(v[i].norm()),
             "heading_deg": yaw_deg(v[i, 0], v[i, 1]) % 360.0,
             "asr": float(skate[i]), "ancr": float(ground[i]),
             "lowest_joint_m": float(joints[i, ..., 1].min())} for i in range(joints.shape[0])]
