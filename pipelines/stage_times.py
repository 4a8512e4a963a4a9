"""DVC stage `stage_times`: each stage's wall time from the MLflow runs (primal.stages.stage_times).

    python pipelines/stage_times.py profile=cpu
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.stages import stage_times

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    stage_times.run(cfg, ROOT)


if __name__ == "__main__":
    main()
