"""DVC stage `synthesize`: write the embedded synthetic dataset (AMASS-layout SMPL-X N npz files).

The data are procedural, not motion capture: they exist so the whole pipeline runs anywhere.
Real results need AMASS (`data.amass_root=/path/to/AMASS`).
"""
from __future__ import annotations

import hydra
from omegaconf import DictConfig

from common import ROOT, tracked

from primal.data.synthetic import generate_dataset
from primal.io_utils import atomic_path


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    s = cfg.data.synthetic
    with tracked(cfg, "synthesize") as run, atomic_path(ROOT / cfg.data.raw_dir) as tmp:
        files = generate_dataset(tmp, sequences_per_subset=s.sequences_per_subset, seconds=s.seconds, seed=cfg.seed)
        run.log_metrics({"files": len(files)})
    print(f"wrote {len(files)} synthetic files to {cfg.data.raw_dir}")


if __name__ == "__main__":
    main()
