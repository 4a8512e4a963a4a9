"""DVC stage `pretrain@<variant>`: train a denoiser on the prepared store (primal.stages.pretraining).

    python pipelines/pretrain.py profile=cpu model=adaln data.horizon=8
    python pipelines/pretrain.py -m model=incontext,adaln data.horizon=8,15   # a sweep: returns the loss

The baselines of docs/models.md#baselines train here too (`model=dip`, `model=dart`).
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.stages import pretraining

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float:
    return pretraining.run(cfg, ROOT)


if __name__ == "__main__":
    main()
