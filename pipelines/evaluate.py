"""DVC stages `evaluate@<protocol>-<model>` and `gather@<protocol>` (primal.stages.evaluation).

    python pipelines/evaluate.py profile=cpu eval.protocol=realism                   # every model, one report
    python pipelines/evaluate.py profile=cpu eval.protocol=realism eval.part=dip     # one model's part
    python pipelines/evaluate.py profile=cpu eval.protocol=realism eval.gather=true  # the parts -> the report
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.stages import evaluation

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    evaluation.run(cfg, ROOT)


if __name__ == "__main__":
    main()
