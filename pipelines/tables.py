"""DVC stage `tables`: the paper's tables from the evaluation metric files (primal.stages.tables).

    python pipelines/tables.py profile=cpu
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.stages import tables

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    tables.run(cfg, ROOT)


if __name__ == "__main__":
    main()
