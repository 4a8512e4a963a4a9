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

from fakes import write_fake_store

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def pretrain_cmd(tmp: Path, name: str, steps: int) -> list[str]:
    return [sys.executable, str(ROOT / "pipelines/pretrain.py"), "profile=smoke", f"data.store_dir={tmp}/store",
            f"data.report_dir={tmp}/reports", f"train.ckpt_dir={tmp}/{name}/ckpt", f"train.out_dir={tmp}/{name}/out",
            f"train.report_dir={tmp}/{name}/report", f"train.max_steps={steps}", "train.ckpt_every=20",
            f"tracking.uri=sqlite:///{tmp}/mlflow.db", f"hydra.run.dir={tmp}/{name}/hydra"]


def weights(path: Path) -> dict[str, torch.Tensor]:
    state = torch.load(path, map_location="cpu", weights_only=False)["state_dict"]
    return {k: v for k, v in state.items() if k.startswith(("model.", "ema."))}


def run(cmd: list[str]) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]


def test_sigkill_and_resume_matches_uninterrupted_run(tmp_path):
    write_fake_store(tmp_path / "store")
    (tmp_path / "reports").mkdir()
    (tmp_path / "reports" / "data_report.json").write_text("{}")
    steps = 120
    run(pretrain_cmd(tmp_path, "full", steps))
    full = weights(tmp_path / "full/out/model.ckpt")

    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(pretrain_cmd(tmp_path, "killed", steps), cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ckpt = tmp_path / "killed/ckpt"
    deadline = time.time() + 240
    while not list(ckpt.glob("step=*.ckpt")) and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    time.sleep(0.5)
    interrupted = proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert interrupted, "training finished before it could be killed; raise `steps`"
    assert not (tmp_path / "killed/out/model.ckpt").exists()  # no half-written final output
    run(pretrain_cmd(tmp_path, "killed", steps))
    resumed = weights(tmp_path / "killed/out/model.ckpt")
    assert full.keys() == resumed.keys()
    for k in full:
        assert torch.equal(full[k], resumed[k]), k
    assert (tmp_path / "killed/report/metrics.json").exists()
    assert (tmp_path / "killed/report/loss.png").stat().st_size > 0
