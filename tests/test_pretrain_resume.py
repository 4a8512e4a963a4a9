"""The pretraining entry point: checkpoints, outputs, and exact resume after SIGKILL."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from fakes import ROOT, fake_workspace, pretrain_args, run_pipeline

pytestmark = pytest.mark.slow
STEPS = 120


def weights(path: Path) -> dict[str, torch.Tensor]:
    state = torch.load(path, map_location="cpu", weights_only=False)["state_dict"]
    return {k: v for k, v in state.items() if k.startswith(("model.", "ema."))}


def test_sigkill_and_resume_matches_uninterrupted_run(tmp_path):
    fake_workspace(tmp_path)
    # a cosine lr schedule: its state must resume with the weights, the optimiser and the RNG
    args = lambda name: pretrain_args(tmp_path, name, STEPS, "train.ckpt_every=20", "train.lr_schedule=cosine",  # noqa: E731
                                      "train.lr_min_ratio=0.1")
    run_pipeline("pretrain.py", *args("full"))
    full = weights(tmp_path / "full/out/model.ckpt")

    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, str(ROOT / "pipelines/pretrain.py"), *args("killed")], cwd=ROOT,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ckpt = tmp_path / "killed/ckpt"
    deadline = time.time() + 240
    while not list(ckpt.glob("step=*.ckpt")) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    time.sleep(0.5)
    interrupted = proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert interrupted, "training finished before it could be killed; raise STEPS"
    assert not (tmp_path / "killed/out/model.ckpt").exists()  # no half-written final output
    run_pipeline("pretrain.py", *args("killed"))
    resumed = weights(tmp_path / "killed/out/model.ckpt")
    assert full.keys() == resumed.keys()
    for k in full:
        assert torch.equal(full[k], resumed[k]), k
    assert (tmp_path / "killed/report/metrics.json").exists()
    assert (tmp_path / "killed/report/loss.png").stat().st_size > 0


def test_a_finished_run_resumed_again_keeps_its_training_figures(tmp_path):
    """`dvc repro` re-runs a finished pretraining stage when only its code changed: the resume has no
    step left, so the metrics keep the figures of the run that trained (not an empty set)."""
    import json

    fake_workspace(tmp_path)
    args = pretrain_args(tmp_path, "done", 4)
    run_pipeline("pretrain.py", *args)
    first = json.loads((tmp_path / "done/report/metrics.json").read_text())
    (tmp_path / "done/report/metrics.json").unlink()  # as `dvc repro` removes a stage's outputs before it runs it
    run_pipeline("pretrain.py", *args)  # resumes from last.ckpt at the last step
    again = json.loads((tmp_path / "done/report/metrics.json").read_text())
    assert "loss" in first and again == first


def test_a_finished_run_with_other_settings_or_data_trains_afresh(tmp_path):
    """A changed setting (or training data) with the same checkpoint folder is a new run: resuming
    the finished one would hand back the old weights as the new settings' result."""
    fake_workspace(tmp_path)
    run_pipeline("pretrain.py", *pretrain_args(tmp_path, "run", 4))
    out = run_pipeline("pretrain.py", *pretrain_args(tmp_path, "run", 4, "train.loss.fk=3.0"))
    assert "trained with other settings than this run's (run.json differs): not resumed" in out
    run_pipeline("pretrain.py", *pretrain_args(tmp_path, "fresh", 4, "train.loss.fk=3.0"))
    assert weights(tmp_path / "run/out/model.ckpt").keys() == weights(tmp_path / "fresh/out/model.ckpt").keys()
    for k, v in weights(tmp_path / "fresh/out/model.ckpt").items():
        assert torch.equal(v, weights(tmp_path / "run/out/model.ckpt")[k]), k
    assert "not resumed" not in run_pipeline("pretrain.py", *pretrain_args(tmp_path, "run", 6, "train.loss.fk=3.0"))


def test_a_run_resumed_from_its_last_step_past_the_periodic_checkpoints_trains_as_one_run(tmp_path):
    """7 steps (checkpoints at 5 and, at the end, 7), then resumed to 10: the weights of one 10-step run."""
    fake_workspace(tmp_path)
    run_pipeline("pretrain.py", *pretrain_args(tmp_path, "split", 7, "train.ckpt_every=5"))
    run_pipeline("pretrain.py", *pretrain_args(tmp_path, "split", 10, "train.ckpt_every=5"))
    run_pipeline("pretrain.py", *pretrain_args(tmp_path, "whole", 10, "train.ckpt_every=5"))
    split, whole = weights(tmp_path / "split/out/model.ckpt"), weights(tmp_path / "whole/out/model.ckpt")
    assert split.keys() == whole.keys() and all(torch.equal(split[k], whole[k]) for k in whole)
