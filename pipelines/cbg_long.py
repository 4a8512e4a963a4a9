"""DVC stage `cbg_long`: classifier-based guidance over 8 s, errors at the end (primal.diagnostics.cbg_long).

    python pipelines/cbg_long.py profile=cpu      # -> reports/diagnostics/cbg_long/
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.diagnostics import cbg_long

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    cbg_long.run(cfg, ROOT)


if __name__ == "__main__":
    main()
