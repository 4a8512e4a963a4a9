"""Hydra callback grouping a multirun's jobs under one parent MLflow run."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from primal import tracking


class MlflowSweepCallback(Callback):
    """Creates the parent run at sweep start; jobs find its id in ``<sweep dir>/mlflow_parent_run_id``."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        if not config.tracking.enabled:
            return
        sweep_dir = Path(config.hydra.sweep.dir)
        sweep_dir.mkdir(parents=True, exist_ok=True)
        run_id = tracking.start_parent_run(config.tracking.uri, config.experiment,
                                           f"{config.experiment}/sweep/{config.hydra.job.name}")
        (sweep_dir / "mlflow_parent_run_id").write_text(run_id)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        marker = Path(config.hydra.sweep.dir) / "mlflow_parent_run_id"
        if config.tracking.enabled and marker.exists():
            tracking.end_run(config.tracking.uri, marker.read_text().strip())
