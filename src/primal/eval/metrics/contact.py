"""Foot skating and floor penetration: ASR (PRIMAL's and the GMD/OmniControl variant) and ANCR."""
from __future__ import annotations

from typing import Any

import torch

from primal.eval.metrics.config import (MetricConfig, MetricResult, _heights, _horizontal, _is_ragged, _joint_batch,
                                        _need_frames, _ragged, _result)


# ----------------------------------------------------------------------------------------------
# foot skating and penetration
# ----------------------------------------------------------------------------------------------

def _foot_speeds(j: torch.Tensor, cfg: MetricConfig) -> torch.Tensor:
    """(B, T, J, 3) -> horizontal speeds of the feet (B, T-1, F) in m/s, for frames 1..T-1."""
    feet = _horizontal(j[:, :, list(cfg.foot_joints)], cfg)
    return (feet[:, 1:] - feet[:, :-1]).norm(dim=-1) * cfg.fps


def asr(joints: Any, cfg: MetricConfig | None = None) -> MetricResult:
    """Average skating ratio, PRIMAL's definition (package docstring). ``frames``: (B, T-1) bool."""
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
    """Skating ratio, GMD/OmniControl variant (either foot, window-averaged speed; package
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
    """Average non-collision ratio (package docstring). ``frames``: (B, T) bool, True = collides."""
    cfg = cfg or MetricConfig()
    if _is_ragged(joints):
        return _ragged(ancr, joints, cfg)
    j = _joint_batch(joints)
    _need_frames(j, 1, "ancr")
    lowest = _heights(j, cfg).min(dim=-1).values                   # (B, T)
    collide = lowest < cfg.penetration_height
    return _result(1.0 - collide.to(torch.float64).mean(dim=1), collide)
