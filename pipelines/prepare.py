"""DVC stage `prepare`: raw files (embedded synthetic or AMASS) -> prepared store + data report."""
from __future__ import annotations

from pathlib import Path

import hydra
from omegaconf import DictConfig

from common import ROOT, body_from_cfg, save_config, tracked

from primal.data.prepare import prepare_store, report_markdown
from primal.io_utils import write_json, write_text


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    d = cfg.data
    raw = Path(d.amass_root) if d.amass_root else ROOT / d.raw_dir
    report_dir = ROOT / d.report_dir
    with tracked(cfg, "prepare", source=str(raw)) as run:
        report = prepare_store(raw, ROOT / d.store_dir, body_from_cfg(cfg), d.train_subsets, d.test_subsets,
                               fps=d.fps, min_frames=d.min_frames, on_error=d.on_error)
        report["profile"] = cfg.profile_name
        report["data"] = "AMASS" if d.amass_root else "embedded synthetic (not AMASS)"
        report["root"] = str(d.amass_root or d.raw_dir)  # as configured: no machine-specific prefix
        write_json(report_dir / "data_report.json", report)
        write_text(report_dir / "data_report.md", report_markdown(report))
        save_config(cfg, report_dir / "prepare_config.yaml")
        run.log_metrics({"accepted": report["accepted"], "rejected": report["rejected_count"],
                         "frames_train": report["frames"]["train"], "frames_test": report["frames"]["test"]})
        run.log_artifact(report_dir / "data_report.json")
        run.log_artifact(report_dir / "data_report.md")
    print(report_markdown(report))


if __name__ == "__main__":
    main()
