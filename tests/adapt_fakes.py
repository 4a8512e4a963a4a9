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


# metrics files of the adaptation protocols (reports/eval/{action,target}/metrics.json), for the tables
def summary(**kw):
    return {"asr": 0.2, "ancr": 1.0, "ard": 0.05, "num_sequences": 10, "non_finite": 0, "checkpoint": "x.pt",
            "num_steps": 50, **kw}


def action_metrics():
    by = {"kick": {"r_precision": 1.0}, "walk": {"r_precision": 0.5}}
    return {"protocol": "action", "profile": "cpu", "labels": ["kick", "walk"], "order": ["controlnet", "base"],
            "models": {"controlnet": summary(r_precision=0.75, by_action=by, non_finite=2),
                       "base": summary(r_precision=0.5, by_action=by)},
            "skipped": {"finetune": "models/adapt/finetune_action/adaptor.pt not found"},
            "ground_truth": summary(r_precision=1.0), "gamma": 1.0, "num_frames": 90, "seed": 0,
            "base_checkpoint": "models/incontext_15f/model.ckpt", "spacing": "trailing",
            "initial_states": {"total": 5, "chunk_frames": 90,
                               "subsets": {"kick": {"requested": 4, "available": 2, "selected": 2}}},
            "classifier": {"path": "models/classifier/classifier.pt", "metrics": {"top1": 1.0}}}


def target_metrics():
    by = {"1": {"target_error": 0.4, "reached": 0.5}, "1.5": {"target_error": 0.8, "reached": 0.0}}
    return {**action_metrics(), "protocol": "target", "labels": [],
            "models": {"controlnet": summary(target_error=0.6, reached=0.25, final_distance=0.9, by_distance=by)},
            "order": ["controlnet"], "skipped": {},
            "ground_truth": {**summary(), "target_error": None, "reached": None},
            "conditions": {"distances": [1.0, 1.5], "directions_deg": [0, 90], "success_radius": 0.3}}
