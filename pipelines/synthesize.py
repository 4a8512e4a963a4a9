"""DVC stage `synthesize`: write the embedded synthetic dataset (AMASS-layout SMPL-X N npz files).

The data are procedural, not motion capture: they exist so the whole pipeline runs anywhere.
Real results need AMASS (`data.amass_root=/path/to/AMASS`).
"""
from __future__ import annotations

import hydra
from omegaconf import DictConfig

from common import ROOT, tracked

from primal.data.synthetic import generate_dataset


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    s = cfg.data.synthetic
    with tracked(cfg, "synthesize") as run:
        manifest = generate_dataset(ROOT / cfg.data.raw_dir, s.sizes, seconds=s.seconds, seed=cfg.seed)
        run.log_metrics({"files": manifest["num_files"], "seconds": manifest["generation_seconds"]})
    print(f"wrote {manifest['num_files']} synthetic files to {cfg.data.raw_dir} "
          f"in {manifest['generation_seconds']:.1f} s")


if __name__ == "__main__":
    main()
