"""The data stages: ``synthesize``, ``prepare`` and ``prepare_actions``.

- ``synthesize``: the embedded synthetic dataset (AMASS-layout SMPL-X N npz files) under
  ``data.raw_dir``. The data are procedural, not motion capture: they exist so the whole pipeline
  runs anywhere; real results need AMASS (``data.amass_root=/path/to/AMASS``).
- ``prepare``: raw files (embedded synthetic or AMASS) -> the prepared store ``data.store_dir`` +
  its data report (``data.report_dir``).
- ``prepare_actions``: the few-shot labelled clips -> a split store + data report
  (docs/adaptation.md#data). Without ``adapt.data_root`` the embedded synthetic clips of jump,
  kick, punch, run and walk are written to ``adapt.synthetic_dir`` first. The clips are read with
  ``prepare``'s checks, split per label into ``<adapt.store_dir>/{train,test}`` and described in
  ``<adapt.data_report_dir>/data_report.{json,md}``.
"""
from __future__ import annotations

import os
from pathlib import Path

from omegaconf import DictConfig

from primal.io_utils import write_json, write_text
from primal.stages.common import beside_pipeline, body_from_cfg, joint_map_from_cfg, save_config, tracked


# the data and output settings of the labelled store (primal.stages.common.beside_pipeline)
LABELLED_SETTINGS = (("adapt.data_root", "adapt.synthetic_sizes", "bvh.joint_map"), ("adapt.synthetic_dir", "adapt.store_dir", "adapt.data_report_dir"))


def synthesize(cfg: DictConfig, root: Path) -> dict:
    """Stage ``synthesize``; returns the dataset's manifest."""
    from primal.data.synthetic import generate_dataset

    s = cfg.data.synthetic
    with tracked(cfg, "synthesize") as run:
        manifest = generate_dataset(root / cfg.data.raw_dir, s.sizes, seconds=s.seconds, seed=cfg.seed,
                                    workers=int(s.workers or os.cpu_count() or 1))
        run.log_metrics({"files": manifest["num_files"], "seconds": manifest["generation_seconds"]})
    print(f"wrote {manifest['num_files']} synthetic files to {cfg.data.raw_dir} "
          f"in {manifest['generation_seconds']:.1f} s")
    return manifest


def prepare(cfg: DictConfig, root: Path) -> dict:
    """Stage ``prepare``; returns the data report."""
    from primal.data.prepare import prepare_store, report_markdown

    beside_pipeline(cfg, ("data.amass_root", "data.raw_dir", "bvh.joint_map"), ("data.store_dir", "data.report_dir"))
    d = cfg.data
    raw = Path(d.amass_root) if d.amass_root else root / d.raw_dir
    report_dir = root / d.report_dir
    with tracked(cfg, "prepare", source=str(raw)) as run:
        report = prepare_store(raw, root / d.store_dir, body_from_cfg(cfg), d.train_subsets, d.test_subsets,
                               fps=d.fps, on_error=d.on_error, joint_map=joint_map_from_cfg(cfg))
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
    return report


def prepare_labelled_data(cfg: DictConfig, root: Path) -> dict:
    """Read (after synthesising, by default) and split the labelled clips; write the store and
    report; return the report (also the adaptation stage's first step unless ``adapt.prepare_data=false``)."""
    from primal.data.labelled import labelled_report_markdown, read_labelled, write_labelled_store
    from primal.data.synthetic_actions import generate_action_dataset

    beside_pipeline(cfg, *LABELLED_SETTINGS)
    a = cfg.adapt
    clips = Path(a.data_root) if a.data_root else root / a.synthetic_dir
    if not a.data_root:
        generate_action_dataset(clips, a.synthetic_sizes, seed=cfg.seed)
    data = read_labelled(clips, body_from_cfg(cfg), fps=cfg.data.fps,
                         test_fraction=a.test_fraction, seed=cfg.seed, on_error=a.on_error,
                         joint_map=joint_map_from_cfg(cfg))
    write_labelled_store(data, root / a.store_dir)
    report = {**data.report, "synthetic": not a.data_root, "profile": cfg.profile_name,
              "root": str(a.data_root or a.synthetic_dir),
              "data": f"labelled mocap from {a.data_root}" if a.data_root
              else "embedded synthetic action clips (not motion capture)"}
    report_dir = root / a.data_report_dir
    write_json(report_dir / "data_report.json", report)
    write_text(report_dir / "data_report.md", labelled_report_markdown(report))
    return report


def prepare_actions(cfg: DictConfig, root: Path) -> dict:
    """Stage ``prepare_actions``: :func:`prepare_labelled_data`, tracked; returns the report."""
    from primal.data.labelled import labelled_report_markdown

    with tracked(cfg, "prepare_actions", source=str(cfg.adapt.data_root or cfg.adapt.synthetic_dir)) as run:
        report = prepare_labelled_data(cfg, root)
        run.log_metrics({"accepted": report["accepted"], "rejected": report["rejected_count"],
                         "seconds": report["seconds"]})
    print(labelled_report_markdown(report))
    return report
