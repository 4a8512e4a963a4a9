"""How far the training corpus is from real motion, and how far real states reach in the normaliser's units
(primal.diagnostics.corpus_coverage): NOT a DVC stage,
its clips (diagnostics.corpus_coverage.clips_dir, by default the real seeds' ../shared/data/mocap) lie
outside the repository.

    python pipelines/corpus_coverage.py profile=cpu    # -> reports/diagnostics/corpus_coverage/ (+ manifest.json)

Without the clips it says so in one line and writes nothing.
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.diagnostics import corpus_coverage

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    corpus_coverage.run(cfg, ROOT)


if __name__ == "__main__":
    main()
