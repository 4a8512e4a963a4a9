"""Continuations of real clips the models never saw (primal.diagnostics.real_seeds): NOT a DVC stage,
its clips (diagnostics.real_seeds.clips_dir, ../shared/data/mocap) lie outside the repository.

    python pipelines/real_seeds.py profile=cpu    # -> reports/diagnostics/real_seeds/ (+ manifest.json)

Without the clips it says so in one line and writes nothing.
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.diagnostics import real_seeds

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    real_seeds.run(cfg, ROOT)


if __name__ == "__main__":
    main()
