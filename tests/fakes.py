"""Small fake data shared by tests (not a fixture file: import what you need)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

from primal.body.models import MannequinBody
from primal.data.store import SequenceRecord, write_split


def smooth_motion(frames: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A smooth random motion: transl (T, 3), pose (T, 22, 3) axis-angle, betas (16,)."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None] / 30.0
    phase = rng.uniform(0, 2 * np.pi, (1, 22, 3))
    pose = 0.25 * np.sin(2 * np.pi * 1.2 * t[:, :, None] + phase) * rng.uniform(0.2, 1, (1, 22, 3))
    pose[:, 0] = [0.0, 1.0, 0.0] * t + 0.05 * np.sin(t)
    transl = np.concatenate([0.8 * t, 0.95 + 0.02 * np.sin(8 * t), 0.3 * t], axis=1)
    return transl.astype(np.float32), pose.astype(np.float32), rng.normal(0, 0.5, 16).astype(np.float32)


def write_fake_store(root: str | Path, sequences: int = 3, frames: int = 60) -> Path:
    """A prepared store with smooth random train and test sequences."""
    body = MannequinBody()
    root = Path(root)
    for split, offset in (("train", 0), ("test", 100)):
        records = []
        for i in range(sequences):
            transl, pose, betas = smooth_motion(frames, offset + i)
            with torch.no_grad():
                joints = body.joints(torch.from_numpy(betas), torch.from_numpy(transl),
                                     torch.from_numpy(pose[:, 0]), torch.from_numpy(pose[:, 1:])).numpy()
            records.append(SequenceRecord(f"S/s{i}/seq{i}", "CMU" if split == "train" else "SFU", transl, pose,
                                          joints, betas, 120.0))
        write_split(root / split, records)
    return root


ROOT = Path(__file__).resolve().parents[1]


def run_pipeline(script: str, *args: str, timeout: int = 300) -> str:
    """Run ``pipelines/<script>`` with Hydra overrides in a subprocess; fail the test with its stderr."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MLFLOW_DISABLE_TELEMETRY": "true"}
    out = subprocess.run([sys.executable, str(ROOT / "pipelines" / script), *args], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{script} {' '.join(args)}\n{out.stdout[-2000:]}\n{out.stderr[-3000:]}"
    return out.stdout


def fake_workspace(tmp: str | Path, data_report: str = "{}") -> Path:
    """A temp workspace for the stages: ``store/`` (fake prepared data) and ``reports/data_report.json``."""
    tmp = Path(tmp)
    write_fake_store(tmp / "store")
    (tmp / "reports").mkdir(exist_ok=True)
    (tmp / "reports" / "data_report.json").write_text(data_report)
    return tmp


def pretrain_args(tmp: str | Path, name: str, steps: int, *extra: str) -> list[str]:
    """Overrides of pipelines/pretrain.py for a smoke run in workspace ``tmp`` under ``tmp/name``."""
    return ["profile=smoke", f"data.store_dir={tmp}/store", f"data.report_dir={tmp}/reports",
            f"train.ckpt_dir={tmp}/{name}/ckpt", f"train.out_dir={tmp}/{name}/out",
            f"train.report_dir={tmp}/{name}/report", f"train.max_steps={steps}",
            f"tracking.uri=sqlite:///{tmp}/mlflow.db", f"hydra.run.dir={tmp}/{name}/hydra", *extra]


def smoke_checkpoint(tmp: str | Path, name: str, steps: int, *extra: str) -> Path:
    """Train with pipelines/pretrain.py in workspace ``tmp``; return ``tmp/name/out/model.ckpt``."""
    run_pipeline("pretrain.py", *pretrain_args(tmp, name, steps, *extra))
    return Path(tmp) / name / "out" / "model.ckpt"


# --- the diagnostics (primal.diagnostics) ---------------------------------------------------------
def compose_config(*overrides: str):
    """conf/config.yaml + Hydra overrides, composed as ``@hydra.main`` does (no Hydra run: ``run_name`` set)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
            return compose("config", overrides=["run_name=test", *overrides])
    finally:
        GlobalHydra.instance().clear()


def diagnostics_workspace(tmp: str | Path, models: tuple[str, ...] = (), data: str = "embedded synthetic (not AMASS)",
                          sequences: int = 3, frames: int = 60) -> Path:
    """A repository-like root for the diagnostics: ``store/`` (fake prepared data),
    ``reports/data_report.json`` and, for each of ``models``, an untrained tiny
    ``models/<name>/model.ckpt``. Compose its config with :func:`diagnostics_config`."""
    from adapt_fakes import write_base_checkpoint

    tmp = Path(tmp)
    write_fake_store(tmp / "store", sequences, frames)
    (tmp / "reports").mkdir(parents=True, exist_ok=True)
    (tmp / "reports" / "data_report.json").write_text('{"data": "%s"}' % data)
    for name in models:
        write_base_checkpoint(tmp / "models" / name / "model.ckpt")
    return tmp


def diagnostics_config(*overrides: str):
    """The smoke profile's config for a :func:`diagnostics_workspace` (paths relative to its root), no MLflow."""
    return compose_config("profile=smoke", "data.store_dir=store", "data.report_dir=reports", "eval.model_dir=models",
                          "tracking.enabled=false", *overrides)


class FakeRollout:
    """A stand-in for :class:`primal.rollout.generator.Rollout`: every joint moves along +z at
    ``speed`` m/s from the pelvis of the last initial frame, shifted by ``noise`` x one draw of the
    noise generator per sequence. Records the batch size and frames of every call."""

    required_frames = 2
    frames_per_segment = 14

    def __init__(self, speed: float = 1.0, noise: float = 0.0) -> None:
        self.speed, self.noise, self.calls = speed, noise, []

    def generate(self, init_transl, init_rotmats, betas, num_frames, generator=None, **kwargs):
        from types import SimpleNamespace

        b = init_transl.shape[0]
        self.calls.append((b, num_frames))
        t = torch.arange(1, num_frames + 1, dtype=torch.float32) / 30.0
        joints = init_transl[:, -1][:, None, None, :].repeat(1, num_frames, 22, 1).clone()
        joints[..., 2] += self.speed * t[None, :, None]
        joints[..., 1] = torch.linspace(0.0, 1.6, 22)[None, None]  # feet on the floor, head up
        joints[:, :, 1, 0] += 0.1  # the hips apart along x: the body faces +z
        joints[:, :, 2, 0] -= 0.1
        if self.noise:
            joints = joints + self.noise * torch.randn(b, 1, 1, 3, generator=generator)
        return SimpleNamespace(joints=joints)
