"""DVC stage `fidelity`: why rollouts lose speed or jitter, one measured cause per row (primal.diagnostics.fidelity).

    python pipelines/fidelity.py profile=cpu      # -> reports/diagnostics/fidelity/
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.diagnostics import fidelity

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    fidelity.run(cfg, ROOT)


if __name__ == "__main__":
    main()
