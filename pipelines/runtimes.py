"""diagnostics/dvc.yaml stage `runtimes`: the protocols on torch and on the ONNX runtimes, side by side
(primal.diagnostics.runtimes).

    python pipelines/runtimes.py profile=cpu      # -> reports/diagnostics/runtimes/
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.diagnostics import runtimes

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    runtimes.run(cfg, ROOT)


if __name__ == "__main__":
    main()
