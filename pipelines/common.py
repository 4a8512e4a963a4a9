"""Shared glue for the Hydra entry points: config <-> library objects, tracking, outputs."""
from __future__ import annotations

import os
import sys
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))  # run from a checkout without installing

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
os.environ.setdefault("DVC_NO_ANALYTICS", "1")

from primal import tracking  # noqa: E402
from primal.body.models import make_body  # noqa: E402
from primal.io_utils import write_text  # noqa: E402


def body_from_cfg(cfg: DictConfig):
    """The body model the config names."""
    return make_body(cfg.body.kind, cfg.body.model_path, cfg.body.num_betas)


def resolved(cfg: DictConfig) -> dict:
    """The resolved config as plain containers (hydra's own node dropped)."""
    return OmegaConf.to_container(cfg, resolve=True)


def save_config(cfg: DictConfig, path: str | Path) -> None:
    """Write the resolved config next to a stage's outputs."""
    write_text(path, OmegaConf.to_yaml(cfg, resolve=True))


def resume_point(ckpt_dir: Path, resume: bool, max_steps: int) -> str | None:
    """The checkpoint a training run resumes from: ``<ckpt_dir>/last.ckpt`` when resuming is on and
    it has not gone past ``max_steps``. One from a longer run is not resumed (its weights are not
    this run's result): the folder is cleared and training starts afresh."""
    import shutil

    import torch

    last = Path(ckpt_dir) / "last.ckpt"
    if not (resume and last.exists()):
        return None
    step = int(torch.load(last, map_location="cpu", weights_only=True, mmap=True)["global_step"])
    if step <= int(max_steps):
        return str(last)
    print(f"{last}: {step} steps trained, more than max_steps={max_steps}: not resumed, training afresh")
    shutil.rmtree(ckpt_dir)
    return None


def training_figures(trainer, report_dir: Path, resumed: bool) -> dict:
    """The run's ``train/`` figures; a resumed run with no step left to train keeps the numbers of
    the run that trained (``<report_dir>/metrics.json``) instead of emptying them."""
    import json

    figures = {k.split("/", 1)[1]: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("train/")}
    previous = Path(report_dir) / "metrics.json"
    if not figures and resumed and previous.is_file():
        figures = {k: v for k, v in json.loads(previous.read_text()).items()
                   if isinstance(v, (int, float)) and not isinstance(v, bool)}
    return figures


def parent_run_id() -> str | None:
    """In a Hydra multirun, the sweep's parent MLflow run (written by the sweep callback)."""
    try:
        from hydra.core.hydra_config import HydraConfig

        hc = HydraConfig.get()
        marker = Path(hc.sweep.dir) / "mlflow_parent_run_id"
        return marker.read_text().strip() if hc.mode.name == "MULTIRUN" and marker.exists() else None
    except Exception:
        return None


def tracked(cfg: DictConfig, stage: str, **tags):
    """An MLflow run for a stage, named after the experiment and stage, with the resolved config."""
    name = f"{cfg.experiment}/{stage}"
    return tracking.tracked_run(cfg.tracking.uri, cfg.experiment, name, params=resolved(cfg),
                                tags={"primal.stage": stage, "primal.profile": cfg.profile_name, **tags},
                                parent_run_id=parent_run_id(), enabled=cfg.tracking.enabled)
