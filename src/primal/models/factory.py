"""Build a denoiser from a config (docs/models.md).

Every denoiser has ``horizon``, ``dim_state`` and ``model(x_t (B, N, D), t (B,) long, seed (B, D))
-> x0_hat (B, N, D)``. Paper sizes (the defaults): InContext 13,488,139 and AdaLN 17,557,003
parameters (the paper: 13.49 M and 17.56 M); see each module's docstring for the choices behind them.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

from torch import nn

from primal.models.config import DenoiserConfig
from primal.models.registry import build_network, model_config

DENOISER_KINDS = ("incontext", "adaln")  # PRIMAL's own denoisers (registered in primal.models.registry)
PAPER_PARAMS = {"incontext": 13.49e6, "adaln": 17.56e6}


def build_denoiser(cfg: DenoiserConfig | Mapping | None = None, **overrides) -> nn.Module:
    """One of PRIMAL's denoisers for ``cfg`` (a DenoiserConfig or a mapping of its fields), with
    keyword overrides; built through the model registry (:mod:`primal.models.registry`)."""
    cfg = DenoiserConfig() if cfg is None else cfg
    if isinstance(cfg, Mapping):
        cfg = model_config({"kind": "incontext", **dict(cfg)})
    cfg = replace(cfg, **overrides)
    if cfg.kind not in DENOISER_KINDS:
        raise ValueError(f"unknown denoiser kind {cfg.kind!r}; expected one of {sorted(DENOISER_KINDS)}")
    return build_network(cfg)


def num_parameters(model: nn.Module, trainable_only: bool = False) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad or not trainable_only)
