"""DVC stage `adapt@<method>_<control>`: adapt a frozen pretrained base model to a control
(primal.stages.adaptation, docs/adaptation.md).

    python pipelines/adapt.py adapt.method=controlnet adapt.control=action
    python pipelines/adapt.py adapt.method=omnicontrolnet adapt.control=target adapt.base_variant=incontext_15f
    python pipelines/adapt.py adapt.data_root=/path/to/my_labelled_mocap      # <root>/<label>/<files>
"""
from pathlib import Path

import hydra
from omegaconf import DictConfig

from primal.stages import adaptation

ROOT = Path(__file__).resolve().parents[1]


@hydra.main(config_path="../conf", config_name="adaptation", version_base="1.3")
def main(cfg: DictConfig) -> float:
    return adaptation.run(cfg, ROOT)


if __name__ == "__main__":
    main()
