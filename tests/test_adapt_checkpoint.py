"""Adaptor checkpoints (docs/adaptation.md#checkpoints): round trip, base identity, refusals."""
from __future__ import annotations

import shutil

import pytest
import torch
from adapt_fakes import write_base_checkpoint
from test_checkpoint import safe_refusal

from primal.models.adapt import build_adaptor
from primal.models.adapt.checkpoint import (AdaptorCheckpointError, load_adaptor, load_base, read_adaptor_file,
                                            save_adaptor)


def trained_adaptor(base_ckpt, method, control):
    base, _ = load_base(base_ckpt)
    adaptor = build_adaptor(base, method, control)
    with torch.no_grad():  # stand-in for training: every trainable weight moves
        for p in adaptor.parameters():
            if p.requires_grad:
                p.add_(torch.randn_like(p) * 0.1)
    return adaptor.eval()


@pytest.mark.parametrize("kind", ["incontext", "adaln"])
@pytest.mark.parametrize("method,control", [("controlnet", "action"), ("omnicontrolnet", "target"),
                                            ("finetune", "action")])
def test_round_trip(tmp_path, kind, method, control):
    base_ckpt = write_base_checkpoint(tmp_path / "base.ckpt", kind)
    adaptor = trained_adaptor(base_ckpt, method, control)
    save_adaptor(tmp_path / "a.pt", adaptor, base_ckpt, labels=["jump", "kick", "punch", "run", "walk"],
                 config={"lr": 1e-4})
    payload = torch.load(tmp_path / "a.pt", weights_only=True)  # plain values and tensors only
    assert set(payload["weights"]) == set(adaptor.trainable_state())
    if method != "finetune":  # only the adaptor's own weights, not the frozen base
        assert not any(k.startswith("base.") for k in payload["weights"])
    loaded, meta = load_adaptor(tmp_path / "a.pt")
    assert meta["labels"][1] == "kick" and meta["config"] == {"lr": 1e-4}
    x, t, s = torch.randn(2, 15, 267), torch.tensor([3, 40]), torch.randn(2, 267)
    y = torch.tensor([1, 4]) if control == "action" else torch.tensor([[0.5, 1.0], [-2.0, 0.1]])
    with torch.no_grad():
        assert torch.equal(loaded(x, t, s, y), adaptor(x, t, s, y))


def test_base_hash_mismatch_is_refused(tmp_path):
    base_ckpt = write_base_checkpoint(tmp_path / "base.ckpt", seed=0)
    save_adaptor(tmp_path / "a.pt", trained_adaptor(base_ckpt, "controlnet", "action"), base_ckpt)
    moved = tmp_path / "elsewhere" / "moved.ckpt"
    moved.parent.mkdir()
    shutil.copy(base_ckpt, moved)
    write_base_checkpoint(tmp_path / "base.ckpt", seed=1)  # the base was retrained in place
    with pytest.raises(AdaptorCheckpointError) as err:
        load_adaptor(tmp_path / "a.pt")
    msg = str(err.value)
    assert "\n" not in msg and "a.pt" in msg and "sha256" in msg and "base.ckpt" in msg
    # a moved (identical) base is accepted through the override, another file is not
    load_adaptor(tmp_path / "a.pt", base_checkpoint=moved)
    with pytest.raises(AdaptorCheckpointError, match="missing"):
        load_adaptor(tmp_path / "a.pt", base_checkpoint=tmp_path / "nowhere.ckpt")


def test_bad_files_get_one_line_errors(tmp_path):
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    for name in ("junk.pt", "absent.pt"):
        with pytest.raises(AdaptorCheckpointError) as err:
            read_adaptor_file(tmp_path / name)
        assert name in str(err.value) and "\n" not in str(err.value)
    torch.save({"format": "something-else"}, tmp_path / "other.pt")
    with pytest.raises(AdaptorCheckpointError, match="not an adaptor checkpoint"):
        read_adaptor_file(tmp_path / "other.pt")
    # a pickled object is refused, never executed
    torch.save({"format": "primal-adaptor/1", "x": object()}, tmp_path / "pickled.pt")
    with pytest.raises(AdaptorCheckpointError, match="refused: the adaptor checkpoint carries a pickled") as err:
        read_adaptor_file(tmp_path / "pickled.pt")
    safe_refusal(str(err.value), "pickled.pt")
