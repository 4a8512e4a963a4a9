"""DVC stage `synthesize`: write the embedded synthetic dataset (AMASS-layout SMPL-X N npz files;
primal.stages.data).

The data are procedural, not motion capture: they exist so the whole pipeline runs anywhere.
Real results need AMASS (`data.amass_root=/path/to/AMASS`).
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.stages import data

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    data.synthesize(cfg, ROOT)


if __name__ == "__main__":
    main()
