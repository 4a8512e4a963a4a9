"""Glue shared by the stages: config <-> library objects, tracking, paths."""
from __future__ import annotations

import os
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
os.environ.setdefault("DVC_NO_ANALYTICS", "1")

from primal import tracking  # noqa: E402  (after the telemetry defaults)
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


def relative(path: str | Path, root: Path) -> str:
    """``path`` relative to the repository root when it lies inside it (reports name files portably)."""
    p = Path(path)
    return str(p.relative_to(root)) if p.is_absolute() and p.is_relative_to(root) else str(path)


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
