"""DVC stage `gamma_sweep`: R-precision and realism of the action adaptor against the CFG scale (primal.diagnostics.gamma_sweep).

    python pipelines/gamma_sweep.py               # eval.action.sweep_gammas, sweep_methods -> reports/diagnostics/gamma_sweep/

A Hydra multirun of pipelines/evaluate_adapt.py over eval.action.gamma; this run's overrides are passed on to every job.
"""
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from primal.diagnostics import gamma_sweep

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    gamma_sweep.run(cfg, ROOT, list(HydraConfig.get().overrides.task))


if __name__ == "__main__":
    main()
