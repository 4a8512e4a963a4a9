"""DVC stages `evaluate_adapt@action` (Tab. 3) and `evaluate_adapt@target` (primal.stages.adapt_evaluation).

    python pipelines/evaluate_adapt.py eval.protocol=action        # -> reports/eval/action/
    python pipelines/evaluate_adapt.py eval.protocol=target        # -> reports/eval/target/
    python pipelines/evaluate_adapt.py eval.protocol=action eval.action.gamma=2 eval.sweep_out=DIR  # one sweep part
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.stages import adapt_evaluation

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    adapt_evaluation.run(cfg, ROOT)


if __name__ == "__main__":
    main()
