"""DVC stages `videos@<protocol>` (realism | impulses): the perceptual-study sets (docs/study.md;
primal.stages.study_sets).

    python pipelines/videos.py profile=cpu study.protocol=realism
    python pipelines/videos.py profile=cpu study.protocol=impulses
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.stages import study_sets

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    study_sets.run(cfg, ROOT)


if __name__ == "__main__":
    main()
