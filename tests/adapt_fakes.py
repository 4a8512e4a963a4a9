"""Tiny base checkpoints for the adaptation tests (not a fixture file: import what you need)."""
from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import lightning as L
import torch

from primal.models.factory import DenoiserConfig
from primal.train.module import MotorModule, TrainConfig

TINY = {"d_model": 32, "depth": 2, "heads": 4, "ff": 64}


def write_base_checkpoint(path: str | Path, kind: str = "incontext", seed: int = 0) -> Path:
    """A Lightning checkpoint of an untrained tiny base model (random weights from ``seed``)."""
    torch.manual_seed(seed)
    module = MotorModule(model=asdict(DenoiserConfig(kind=kind, **TINY)), train=asdict(TrainConfig(max_steps=10)),
                         body={"kind": "mannequin"})
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": dict(module.hparams),
                "pytorch-lightning_version": L.__version__}, path)
    return path
