"""DVC stage `prepare`: raw files (embedded synthetic or AMASS) -> prepared store + data report
(primal.stages.data).

    python pipelines/prepare.py profile=cpu                                # the embedded synthetic data
    python pipelines/prepare.py data.amass_root=/path/to/AMASS
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.stages import data

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    data.prepare(cfg, ROOT)


if __name__ == "__main__":
    main()
