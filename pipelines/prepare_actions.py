"""DVC stage `prepare_actions`: the few-shot labelled clips -> a split store + data report (docs/adaptation.md#data).

    python pipelines/prepare_actions.py                                   # the embedded SYNTHETIC clips
    python pipelines/prepare_actions.py adapt.data_root=/path/to/labelled # <root>/<label>/<motion files>

Without ``adapt.data_root`` the embedded synthetic clips of jump, kick, punch, run and walk are
written to ``adapt.synthetic_dir`` first. The clips are read with ``prepare``'s checks, split per
label into ``<adapt.store_dir>/{train,test}`` and described in
``<adapt.data_report_dir>/data_report.{json,md}``.
"""
from __future__ import annotations

from pathlib import Path

import hydra
from omegaconf import DictConfig

from common import ROOT, body_from_cfg, tracked

from primal.data.labelled import labelled_report_markdown, read_labelled, write_labelled_store  # noqa: E402
from primal.data.synthetic_actions import generate_action_dataset  # noqa: E402
from primal.io_utils import write_json, write_text  # noqa: E402


def prepare_labelled_data(cfg: DictConfig) -> dict:
    """Read (after synthesising, by default) and split the labelled clips; write the store and report."""
    a = cfg.adapt
    root = Path(a.data_root) if a.data_root else ROOT / a.synthetic_dir
    if not a.data_root:
        generate_action_dataset(root, a.synthetic_sizes, seed=cfg.seed)
    data = read_labelled(root, body_from_cfg(cfg), fps=cfg.data.fps, min_frames=a.min_frames,
                         test_fraction=a.test_fraction, seed=cfg.seed, on_error=a.on_error)
    write_labelled_store(data, ROOT / a.store_dir)
    report = {**data.report, "synthetic": not a.data_root, "profile": cfg.profile_name,
              "root": str(a.data_root or a.synthetic_dir),
              "data": f"labelled mocap from {a.data_root}" if a.data_root
              else "embedded synthetic action clips (not motion capture)"}
    report_dir = ROOT / a.data_report_dir
    write_json(report_dir / "data_report.json", report)
    write_text(report_dir / "data_report.md", labelled_report_markdown(report))
    return report


@hydra.main(config_path="../conf", config_name="adaptation", version_base="1.3")
def main(cfg: DictConfig) -> None:
    with tracked(cfg, "prepare_actions", source=str(cfg.adapt.data_root or cfg.adapt.synthetic_dir)) as run:
        report = prepare_labelled_data(cfg)
        run.log_metrics({"accepted": report["accepted"], "rejected": report["rejected_count"],
                         "seconds": report["seconds"]})
    print(labelled_report_markdown(report))


if __name__ == "__main__":
    main()
