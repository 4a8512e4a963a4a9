"""By-hand runs write beside the pipeline, never over it (primal.stages.common.beside_pipeline): two
entry points run outside ``dvc repro`` with another data root leave ``git status`` and ``dvc status``
as they were, and write their reports and stores under their Hydra run directories."""
from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest
from fakes import ROOT, run_pipeline

from primal.data.synthetic_actions import generate_action_dataset

pytestmark = pytest.mark.slow


def repo_state() -> tuple[str, str]:
    git = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout
    dvc = subprocess.run([shutil.which("dvc") or "dvc", "status"], cwd=ROOT, capture_output=True, text=True).stdout
    return git, dvc


def test_prepare_and_prepare_actions_by_hand_with_another_data_root(tmp_path):
    labelled = tmp_path / "labelled"
    generate_action_dataset(labelled, "smoke")
    raw = tmp_path / "raw"
    for subset, label in (("CMU", "walk"), ("SFU", "run")):
        (raw / subset).mkdir(parents=True)
        for f in sorted((labelled / label).glob("*.npz"))[:2]:
            shutil.copy(f, raw / subset / f.name)
    before = repo_state()
    track = f"tracking.uri=sqlite:///{tmp_path}/mlflow.db"
    out = run_pipeline("prepare.py", "profile=smoke", f"data.amass_root={raw}", f"hydra.run.dir={tmp_path}/run1", track)
    assert "written under" in out
    out = run_pipeline("prepare_actions.py", "profile=smoke", f"adapt.data_root={labelled}",
                       f"hydra.run.dir={tmp_path}/run2", track)
    assert "written under" in out
    assert repo_state() == before
    report = json.loads((tmp_path / "run1/reports/data/data_report.json").read_text())
    assert report["accepted"] == 4 and report["root"] == str(raw)
    assert (tmp_path / "run1/data/prepared/train/meta.json").is_file()
    actions = json.loads((tmp_path / "run2/reports/adapt/data/data_report.json").read_text())
    assert actions["accepted"] == sum(1 for _ in labelled.rglob("*.npz")) and not actions["synthetic"]
    assert (tmp_path / "run2/data/prepared_actions/train/meta.json").is_file()
    assert np.isfinite(report["hours"]["train"])
