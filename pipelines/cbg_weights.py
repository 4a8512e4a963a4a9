"""DVC stage `cbg_weights`: CBG's control errors against the guidance weight and K (primal.diagnostics.cbg_weights).

    python pipelines/cbg_weights.py profile=cpu      # -> reports/diagnostics/cbg_weights/
    python pipelines/cbg_weights.py profile=cpu 'diagnostics.cbg_weights.w_move=[0,50]' 'diagnostics.cbg_weights.num_steps=[10]'
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.diagnostics import cbg_weights

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    cbg_weights.run(cfg, ROOT)


if __name__ == "__main__":
    main()
