"""Checkpoints for inference: the model registry, loading without pickle, refusing pickled objects."""
from __future__ import annotations

import pytest
import torch

from primal.models.checkpoint import CheckpointError, load_trained, read_checkpoint
from primal.models.registry import ModelKind, build_network, kinds, model_kind, register
from primal.train.module import MotorModule

TINY = {"kind": "incontext", "d_model": 32, "depth": 1, "heads": 2, "ff": 64, "dropout": 0.0, "horizon": 4,
        "num_timesteps": 10}
TRAIN = {"max_steps": 10, "num_timesteps": 10, "normalize": True}
BODY = {"kind": "mannequin", "model_path": None, "num_betas": 16}


class Payload:
    """Stands for any object a malicious checkpoint could carry (its unpickling could run code)."""


def save_module(path, module: MotorModule, **extra) -> None:
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": dict(module.hparams), **extra}, path)


def test_every_builtin_kind_is_registered_with_what_loading_needs():
    assert set(kinds()) >= {"incontext", "adaln", "dip", "dart"}
    assert model_kind("dip").baseline and not model_kind("incontext").baseline
    with pytest.raises(ValueError, match="unknown model kind 'unet'"):
        model_kind("unet")


def test_load_trained_gives_the_ema_network_and_body_without_lightning(tmp_path):
    torch.manual_seed(0)
    module = MotorModule(dict(TINY), dict(TRAIN), dict(BODY))
    with torch.no_grad():
        for p in module.ema.model.parameters():
            p.add_(0.01)  # EMA differs from the raw weights
    save_module(tmp_path / "m.ckpt", module)
    trained = load_trained(tmp_path / "m.ckpt")
    assert not trained.network.training and trained.kind.name == "incontext"
    assert hasattr(trained.network, "normalizer")  # a model trained on standardised states keeps its statistics
    for (k, a), b in zip(module.ema.model.state_dict().items(), trained.network.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=k)
    raw = load_trained(tmp_path / "m.ckpt", ema=False)
    torch.testing.assert_close(raw.network.in_proj.weight, module.model.in_proj.weight, rtol=0, atol=0)


def safe_refusal(message: str, name: str) -> None:
    """One line, the file once, what to do, and no advice to switch the check off."""
    assert "\n" not in message and message.count(name) == 1, message
    assert "re-save" in message and "weights_only" not in message and "likely" not in message, message


def test_a_checkpoint_carrying_a_pickled_object_is_refused(tmp_path):
    module = MotorModule(dict(TINY), dict(TRAIN), dict(BODY))
    save_module(tmp_path / "evil.ckpt", module, payload=Payload())
    with pytest.raises(CheckpointError, match="refused: the checkpoint carries a pickled Python object") as err:
        read_checkpoint(tmp_path / "evil.ckpt")
    safe_refusal(str(err.value), "evil.ckpt")
    (tmp_path / "junk.ckpt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="junk.ckpt: not a readable checkpoint"):
        load_trained(tmp_path / "junk.ckpt")
    torch.save({"state_dict": {}}, tmp_path / "bare.ckpt")
    with pytest.raises(CheckpointError, match="no hyper_parameters"):
        load_trained(tmp_path / "bare.ckpt")


def test_a_new_kind_is_one_registry_entry():
    from primal.models.factory import DenoiserConfig
    from primal.models.incontext import InContextDenoiser

    class Wider(InContextDenoiser):
        pass

    register(ModelKind("wider_test", DenoiserConfig, Wider, "primal.train.module:MotorModule"))
    net = build_network({**TINY, "kind": "wider_test"}, normalize=True)
    assert isinstance(net, Wider) and hasattr(net, "normalizer")
    dip = build_network({"kind": "dip", "d_model": 32, "depth": 1, "heads": 2, "ff": 64, "history": 2, "future": 4},
                        normalize=True)
    assert not hasattr(dip, "normalizer")  # the baselines train on raw states, as published
