"""Trained checkpoints for inference: tensors and plain values only (never unpickled), no Lightning.

A checkpoint written by ``pipelines/pretrain.py`` (a Lightning ``.ckpt``) holds the state dict
(``model.*``, its EMA copy ``ema.model.*``, the body's buffers ``body.*``) and the hyper-parameters
(``model``, ``train``, ``body`` mappings). :func:`load_trained` rebuilds the network of the
registered kind (:mod:`primal.models.registry`) and loads it with ``torch.load(weights_only=True)``:
a file carrying pickled Python objects, which could run code when loaded, is refused.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from primal.body.models import BodyModel, make_body
from primal.diffusion.settings import SamplerSettings
from primal.io_utils import load_weights
from primal.models.registry import ModelKind, build_network, make_sampler, model_kind


class CheckpointError(ValueError):
    """A checkpoint that cannot be used; the message names the file and the reason (one line)."""


@dataclass
class TrainedModel:
    """A trained network (eval mode, no gradients on its parameters) with what its rollouts need."""

    network: nn.Module
    body: BodyModel
    hparams: dict[str, Any]
    kind: ModelKind
    path: str

    @property
    def num_timesteps(self) -> int:
        return int(self.hparams["train"].get("num_timesteps", 50))

    def sampler(self, settings: SamplerSettings | None = None):
        """This checkpoint's sampler, as ``settings`` say (None: the defaults)."""
        return make_sampler(self.kind.name, self.num_timesteps, settings)


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The checkpoint's contents, loaded without unpickling; checks the keys inference needs."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: checkpoint not found")
    ck = load_weights(path, CheckpointError, "checkpoint", mmap=True)
    hp = ck.get("hyper_parameters") if isinstance(ck, dict) else None
    if not isinstance(hp, dict) or not all(isinstance(hp.get(k), dict) for k in ("model", "train", "body")):
        raise CheckpointError(f"{path}: no hyper_parameters with model, train and body settings "
                              "(not a checkpoint of pipelines/pretrain.py)")
    if not isinstance(ck.get("state_dict"), dict):
        raise CheckpointError(f"{path}: no state_dict")
    return ck


def _sub_state(state: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    return {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}


def load_trained(path: str | Path, ema: bool = True, device: str | torch.device = "cpu") -> TrainedModel:
    """The network (its EMA weights by default) and body of a trained checkpoint, on ``device``."""
    ck = read_checkpoint(path)
    hp, state = ck["hyper_parameters"], ck["state_dict"]
    try:
        kind = model_kind(hp["model"].get("kind", "incontext"))
        net = build_network(hp["model"], normalize=bool(hp["train"].get("normalize", False)))
        net.load_state_dict(_sub_state(state, "ema.model." if ema else "model."))
        body = make_body(**hp["body"])
        body.load_state_dict(_sub_state(state, "body."))
    except (ValueError, RuntimeError, TypeError, KeyError) as e:
        raise CheckpointError(f"{path}: {' '.join(str(e).split())[:300]}") from None
    net = net.to(device).eval().requires_grad_(False)
    return TrainedModel(net, body.to(device), hp, kind, str(path))
