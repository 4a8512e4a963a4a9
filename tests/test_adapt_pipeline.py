"""pipelines/adapt.py (docs/adaptation.md#training): a smoke adaptor trains, saves, and resumes exactly."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from adapt_fakes import write_base_checkpoint
from fakes import run_pipeline, write_fake_store

from primal.models.adapt.checkpoint import load_adaptor

pytestmark = pytest.mark.slow


def adapt_args(tmp: Path, name: str, steps: int, *extra: str) -> list[str]:
    return ["profile=smoke", f"adapt.base_checkpoint={tmp}/base.ckpt", f"adapt.synthetic_dir={tmp}/actions",
            f"adapt.store_dir={tmp}/{name}/labelled", f"data.store_dir={tmp}/store",
            f"adapt.ckpt_dir={tmp}/{name}/ckpt", f"adapt.out_dir={tmp}/{name}/out",
            f"adapt.report_dir={tmp}/{name}/report", f"adapt.data_report_dir={tmp}/{name}/report",
            f"adapt.max_steps={steps}", "adapt.ckpt_every=2",
            "tracking.enabled=false", f"hydra.run.dir={tmp}/{name}/hydra", *extra]


def weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=True)["weights"]


@pytest.mark.parametrize("control", ["action", "target"])
def test_train_and_resume_without_reinitialising(tmp_path, control):
    write_base_checkpoint(tmp_path / "base.ckpt")
    write_fake_store(tmp_path / "store")
    extra = (f"adapt.control={control}",)
    run_pipeline("adapt.py", *adapt_args(tmp_path, "full", 4, *extra))
    run_pipeline("adapt.py", *adapt_args(tmp_path, "split", 2, *extra))  # stopped at step 2 ...
    first = weights(tmp_path / "split/out/adaptor.pt")
    run_pipeline("adapt.py", *adapt_args(tmp_path, "split", 4, *extra))  # ... resumed to 4
    full, resumed = weights(tmp_path / "full/out/adaptor.pt"), weights(tmp_path / "split/out/adaptor.pt")
    assert full.keys() == resumed.keys() and all(k.startswith(("ctrl.", "zero.", "control.")) for k in full)
    for k in full:
        assert torch.equal(full[k], resumed[k]), k
    assert any(not torch.equal(first[k], resumed[k]) for k in first)  # it did train on after the resume
    metrics = json.loads((tmp_path / "split/report/metrics.json").read_text())
    assert metrics["steps"] == 4 and metrics["steps_this_run"] == 2 and metrics["steps_per_s"] > 0
    adaptor, meta = load_adaptor(tmp_path / "full/out/adaptor.pt")
    assert meta["method"] == "controlnet" and meta["control"] == control
    if control == "action":
        assert meta["labels"] == ["jump", "kick", "punch", "run", "walk"]
        report = json.loads((tmp_path / "full/report/data_report.json").read_text())
        assert report["synthetic"] is True and report["accepted"] == 10


def test_a_checkpoint_past_max_steps_is_not_resumed(tmp_path):
    """A run asked for fewer steps than its checkpoint holds trains afresh (not the longer run's weights)."""
    write_base_checkpoint(tmp_path / "base.ckpt")
    write_fake_store(tmp_path / "store")
    extra = ("adapt.control=target",)
    run_pipeline("adapt.py", *adapt_args(tmp_path, "short", 2, *extra))
    run_pipeline("adapt.py", *adapt_args(tmp_path, "long", 4, *extra))
    out = run_pipeline("adapt.py", *adapt_args(tmp_path, "long", 2, *extra))  # asked for 2 after training 4
    assert "not resumed, training afresh" in out
    short, again = weights(tmp_path / "short/out/adaptor.pt"), weights(tmp_path / "long/out/adaptor.pt")
    assert all(torch.equal(short[k], again[k]) for k in short)
    assert json.loads((tmp_path / "long/report/metrics.json").read_text())["steps"] == 2
    (tmp_path / "long/report/metrics.json").unlink()  # as `dvc repro` removes a stage's outputs before it runs it
    run_pipeline("adapt.py", *adapt_args(tmp_path, "long", 2, *extra))  # resumed with no step left to train
    again = json.loads((tmp_path / "long/report/metrics.json").read_text())
    assert again["steps"] == 2 and again["steps_this_run"] == 2 and again["steps_per_s"] > 0  # the training run's
    assert all(torch.equal(short[k], w) for k, w in weights(tmp_path / "long/out/adaptor.pt").items())


def test_a_checkpoint_over_another_base_or_with_other_settings_is_not_resumed(tmp_path):
    """`dvc repro` after the base model was retrained (same path, new weights) or a setting changed
    must train the adaptor afresh, not resume a finished run over the old base."""
    write_base_checkpoint(tmp_path / "base.ckpt")
    write_fake_store(tmp_path / "store")
    extra = ("adapt.control=target",)
    run_pipeline("adapt.py", *adapt_args(tmp_path, "run", 2, *extra))
    assert "not resumed" in run_pipeline("adapt.py", *adapt_args(tmp_path, "run", 2, "adapt.lr=0.5", *extra))
    assert "not resumed" not in run_pipeline("adapt.py", *adapt_args(tmp_path, "run", 2, "adapt.lr=0.5", *extra))
    write_base_checkpoint(tmp_path / "base.ckpt", seed=1)  # retrained in place
    assert "trained with other settings" in run_pipeline("adapt.py", *adapt_args(tmp_path, "run", 2, "adapt.lr=0.5", *extra))
    write_base_checkpoint(tmp_path / "other.ckpt", seed=1)  # the same new base elsewhere, trained from scratch
    run_pipeline("adapt.py", *adapt_args(tmp_path, "other", 2, "adapt.lr=0.5", *extra),
                 f"adapt.base_checkpoint={tmp_path}/other.ckpt")
    again, fresh = weights(tmp_path / "run/out/adaptor.pt"), weights(tmp_path / "other/out/adaptor.pt")
    assert again.keys() == fresh.keys() and all(torch.equal(again[k], fresh[k]) for k in again)
