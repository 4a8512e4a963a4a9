"""DVC stage `prepare_actions`: the few-shot labelled clips -> a split store + data report
(primal.stages.data, docs/adaptation.md#data).

    python pipelines/prepare_actions.py                                   # the embedded SYNTHETIC clips
    python pipelines/prepare_actions.py adapt.data_root=/path/to/labelled # <root>/<label>/<motion files>
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.stages import data

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="adaptation", version_base="1.3")
def main(cfg: DictConfig) -> None:
    data.prepare_actions(cfg, ROOT)


if __name__ == "__main__":
    main()
