"""The last checkpoint of a training stage is its last step, also when ``ckpt_every`` does not divide
``max_steps`` (primal.train.callbacks.FinalCheckpoint): the stage's model is the trained one, and a
finished run resumed again trains nothing."""
from __future__ import annotations

import torch

from fakes import fake_workspace, pretrain_args, run_pipeline


def step_of(path) -> int:
    return int(torch.load(path, map_location="cpu", weights_only=True, mmap=True)["global_step"])


def test_a_run_between_periodic_checkpoints_ends_on_a_checkpoint_of_its_last_step(tmp_path):
    fake_workspace(tmp_path)
    args = pretrain_args(tmp_path, "run", 7, "train.ckpt_every=5")
    run_pipeline("pretrain.py", *args)
    ckpt = tmp_path / "run" / "ckpt"
    assert sorted(p.name for p in ckpt.glob("step=*.ckpt")) == ["step=5.ckpt", "step=7.ckpt"]
    assert step_of(ckpt / "last.ckpt") == 7 and step_of(tmp_path / "run" / "out" / "model.ckpt") == 7
    last = (ckpt / "last.ckpt").read_bytes()
    run_pipeline("pretrain.py", *args)  # resumed at its end: nothing to train, nothing rewritten
    assert (ckpt / "last.ckpt").read_bytes() == last and len(list(ckpt.glob("step=*.ckpt"))) == 2
