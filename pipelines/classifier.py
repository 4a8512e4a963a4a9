"""DVC stage `classifier`: train the R-precision action classifier (primal.stages.classifier,
docs/adaptation.md#r-precision).

    python pipelines/classifier.py                                   # cpu profile, data/prepared_actions
    python pipelines/classifier.py classifier.store_dir=/tmp/actions profile=smoke
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.stages import classifier

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="classifier", version_base="1.3")
def main(cfg: DictConfig) -> float:
    return classifier.run(cfg, ROOT)


if __name__ == "__main__":
    main()
