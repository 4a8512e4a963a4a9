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


RUN_IDENTITY = "run.json"  # in a checkpoint folder: what its checkpoints were trained as (resume_point)


def resume_point(ckpt_dir: Path, resume: bool, max_steps: int, identity: dict) -> str | None:
    """The checkpoint a training run resumes from: ``<ckpt_dir>/last.ckpt`` when resuming is on, it
    has not gone past ``max_steps`` and it was trained as this run (``identity``: its settings
    without ``max_steps``, and whatever else makes its result, e.g. the base weights' hash; kept in
    ``<ckpt_dir>/run.json``). Otherwise the folder is cleared and training starts afresh: a longer
    run's or a differently configured run's weights are not this run's result."""
    import json
    import shutil

    import torch

    ckpt_dir = Path(ckpt_dir)
    last, marker = ckpt_dir / "last.ckpt", ckpt_dir / RUN_IDENTITY
    identity = json.loads(json.dumps(identity, sort_keys=True, default=str))
    same = marker.is_file() and json.loads(marker.read_text()) == identity
    if resume and last.exists():
        step = int(torch.load(last, map_location="cpu", weights_only=True, mmap=True)["global_step"])
        if step <= int(max_steps) and same:
            return str(last)
        why = (f"{step} steps trained, more than max_steps={max_steps}" if step > int(max_steps) else
               f"trained with other settings than this run's ({marker.name} {'differs' if marker.is_file() else 'missing'})")
        print(f"{last}: {why}: not resumed, training afresh")
    if last.exists() or not same:  # a second DDP rank starting the same fresh run leaves it alone
        shutil.rmtree(ckpt_dir, ignore_errors=True)
        ckpt_dir.mkdir(parents=True)
        marker.write_text(json.dumps(identity, indent=1, sort_keys=True) + "\n")
    return None


def without_max_steps(kwargs: dict) -> dict:
    """Module kwargs as a run's identity (:func:`resume_point`): a resumed run may train longer."""
    return {**kwargs, "train": {k: v for k, v in kwargs["train"].items() if k != "max_steps"}}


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
