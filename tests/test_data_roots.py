"""Every entry of a data root is accounted for: non-regular files and unreadable entries get a report
line like any other rejected file, and both stores share one minimum clip length (one window)."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from primal.body.models import MannequinBody
from primal.data.labelled import read_labelled
from primal.data.loading import MIN_CLIP_FRAMES
from primal.data.prepare import prepare_store
from primal.data.synthetic_actions import generate_action_dataset


@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> dict:
    """The members of one synthetic clip (an AMASS-layout npz)."""
    root = tmp_path_factory.mktemp("actions") / "data"
    generate_action_dataset(root, "smoke")
    with np.load(next((root / "walk").glob("*.npz")), allow_pickle=False) as d:
        return dict(d)


def cut(clip: dict, frames: int) -> dict:
    n = len(clip["trans"])
    return {k: (v[:frames] if v.ndim and v.shape[0] == n else v) for k, v in clip.items()}


def odd_entries(folder: Path) -> dict[str, str]:
    """A directory, a link to a device, a broken link named like motion files -> the reason expected."""
    (folder / "x.npz").mkdir()
    os.symlink("/dev/zero", folder / "y.npz")
    os.symlink(folder / "absent.npz", folder / "z.npz")
    return {"x.npz": "not a regular file: a directory", "y.npz": "not a regular file: a device (through a link)",
            "z.npz": "broken symbolic link"}


def test_prepare_reports_every_entry_and_accepts_one_window(clip, tmp_path):
    root = tmp_path / "raw"
    (root / "CMU").mkdir(parents=True)
    (root / "SFU").mkdir()
    np.savez(root / "CMU" / "long.npz", **clip)
    np.savez(root / "SFU" / "test.npz", **clip)
    np.savez(root / "CMU" / "one_window.npz", **cut(clip, MIN_CLIP_FRAMES))
    np.savez(root / "CMU" / "short.npz", **cut(clip, MIN_CLIP_FRAMES - 1))
    expected = {f"CMU/{k}": v for k, v in odd_entries(root / "CMU").items()}
    report = prepare_store(root, tmp_path / "store", MannequinBody(), ["CMU"], ["SFU"], progress=False)
    reasons = {r["file"]: r["reason"] for r in report["rejected"]}
    assert set(reasons) == {*expected, "CMU/short.npz"}, reasons
    for name, reason in expected.items():
        assert reason in reasons[name], reasons[name]
    assert f"minimum {MIN_CLIP_FRAMES}" in reasons["CMU/short.npz"]
    assert report["accepted"] == 3   # long, one window, test


def test_labelled_reader_reports_every_entry_and_accepts_one_window(clip, tmp_path):
    root = tmp_path / "labelled"
    for label in ("walk", "wave"):
        (root / label).mkdir(parents=True)
        np.savez(root / label / "a.npz", **clip)
        np.savez(root / label / "b.npz", **clip)
    np.savez(root / "walk" / "one_window.npz", **cut(clip, MIN_CLIP_FRAMES))
    np.savez(root / "walk" / "short.npz", **cut(clip, MIN_CLIP_FRAMES - 1))
    expected = {f"wave/{k}": v for k, v in odd_entries(root / "wave").items()}
    data = read_labelled(root, MannequinBody(), progress=False)
    reasons = {r["file"]: r["reason"] for r in data.report["rejected"]}
    assert set(reasons) == {*expected, "walk/short.npz"}, reasons
    for name, reason in expected.items():
        assert reason in reasons[name], reasons[name]
    assert f"minimum {MIN_CLIP_FRAMES}" in reasons["walk/short.npz"]
    assert data.report["accepted"] == 5
    shutil.rmtree(root)
