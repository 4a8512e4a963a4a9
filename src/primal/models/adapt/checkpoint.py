"""Adaptor checkpoints (docs/adaptation.md#checkpoints): only what adaptation trained, plus the
identity of the base checkpoint it was trained on.

The file is a plain dict of tensors and plain values (``torch.load(weights_only=True)`` reads it;
nothing is unpickled):
  format "primal-adaptor/1" | method | control | labels (action names, index order) |
  base {path, sha256, ema} | config (plain dict: training settings, for the record) |
  weights {name: tensor} (the adaptor's trainable parameters: Ctrl_i, Zero_i and the control
  embedding; every parameter for the finetuning baseline)
Loading re-reads the base checkpoint, checks its sha256 and refuses a mismatch: an adaptor
applied to other base weights than its own would silently produce different motion.
"""
from __future__ import annotations

from pathlib import Path

import torch

from primal.io_utils import atomic_path, file_sha256, load_weights
from primal.models.adapt.base import Adaptor
from primal.models.adapt.factory import build_adaptor
from primal.models.checkpoint import load_trained, read_checkpoint

FORMAT = "primal-adaptor/1"


class AdaptorCheckpointError(ValueError):
    """A one-line reason why an adaptor checkpoint cannot be used (names the file)."""


def load_base(path: str | Path, ema: bool = True, map_location: str = "cpu") -> tuple[torch.nn.Module, dict]:
    """The base denoiser (its EMA weights by default) and hyper-parameters of a pretraining
    checkpoint: the one place adaptation reads a base model."""
    trained = load_trained(path, ema=ema, device=map_location)
    return trained.network, trained.hparams


def base_hyperparameters(path: str | Path) -> dict:
    """The ``hyper_parameters`` (model, train, body) of a pretraining checkpoint, read without unpickling."""
    return read_checkpoint(path)["hyper_parameters"]


def save_adaptor(path: str | Path, adaptor: Adaptor, base_checkpoint: str | Path, labels=None,
                 config: dict | None = None, ema: bool = True, weights: dict | None = None) -> None:
    """Write ``adaptor``'s trainable weights (or ``weights``, e.g. their EMA) atomically to ``path``."""
    weights = adaptor.trainable_state() if weights is None else weights
    payload = {
        "format": FORMAT,
        "method": adaptor.method,
        "control": adaptor.control.kind,
        "num_actions": int(getattr(adaptor.control, "num_actions", 0)),
        "labels": list(labels or []),
        "base": {"path": str(base_checkpoint), "sha256": file_sha256(base_checkpoint), "ema": bool(ema)},
        "config": dict(config or {}),
        "weights": {k: v.detach().cpu().clone() for k, v in weights.items()},
    }
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def read_adaptor_file(path: str | Path) -> dict:
    """The checkpoint's dict, validated (weights_only: plain values and tensors only)."""
    path = Path(path)
    if not path.is_file():
        raise AdaptorCheckpointError(f"{path}: adaptor checkpoint not found")
    payload = load_weights(path, AdaptorCheckpointError, "adaptor checkpoint")
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise AdaptorCheckpointError(f"{path}: not an adaptor checkpoint (expected format {FORMAT!r})")
    return payload


def load_adaptor(path: str | Path, base_checkpoint: str | Path | None = None,
                 map_location: str = "cpu", runtime: str = "torch") -> tuple[Adaptor, dict]:
    """(adaptor in eval mode, checkpoint dict) from ``path`` over its base checkpoint.

    ``base_checkpoint`` overrides the stored base path (a moved file); its sha256 must still be
    the stored one. ``runtime``: what runs it (torch | onnx | onnx-int8; the graphs cached beside
    ``path``, :func:`primal.models.onnx_runtime.on_runtime`).
    """
    payload = read_adaptor_file(path)
    base_info = payload["base"]
    base_path = Path(base_checkpoint or base_info["path"])
    if not base_path.is_file():
        raise AdaptorCheckpointError(f"{path}: its base checkpoint {base_path} is missing "
                                     f"(pass the moved file as base_checkpoint=...)")
    digest = file_sha256(base_path)
    if digest != base_info["sha256"]:
        raise AdaptorCheckpointError(
            f"{path}: base checkpoint {base_path} has sha256 {digest[:12]}..., but the adaptor was trained on "
            f"{base_info['path']} with sha256 {base_info['sha256'][:12]}...; retrain the adaptor on this base")
    base, _ = load_base(base_path, ema=base_info["ema"], map_location=map_location)
    adaptor = build_adaptor(base, payload["method"], payload["control"], payload["num_actions"] or 1)
    expected = set(adaptor.trainable_state())
    got = set(payload["weights"])
    if got != expected:
        missing, extra = sorted(expected - got)[:3], sorted(got - expected)[:3]
        raise AdaptorCheckpointError(f"{path}: weights do not match a {payload['method']} {payload['control']} "
                                     f"adaptor over this base (missing {missing}, unexpected {extra})")
    try:
        adaptor.load_state_dict(payload["weights"], strict=False)
    except RuntimeError as err:  # shapes from another base size
        raise AdaptorCheckpointError(f"{path}: weights do not fit this base ({str(err).splitlines()[-1].strip()})") \
            from None
    adaptor = adaptor.to(map_location).eval()
    if runtime != "torch":
        from primal.models.onnx_runtime import cache_dir_of, on_runtime

        return on_runtime(adaptor, runtime, cache_dir_of(path)), payload
    return adaptor, payload
