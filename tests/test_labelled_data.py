"""Few-shot labelled data (docs/adaptation.md#data): folder reader, split, report; synthetic actions."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from primal.body.models import MannequinBody
from primal.data.labelled import LabelledDataError, labelled_report_markdown, read_labelled, write_labelled_store
from primal.data.store import MotionStore
from primal.data.synthetic_actions import ACTIONS, MANIFEST_NAME, generate_action_dataset


@pytest.fixture(scope="module")
def actions(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("actions") / "data"
    generate_action_dataset(root, "smoke")
    return root


def test_synthetic_actions_layout_and_determinism(actions, tmp_path):
    assert sorted(p.name for p in actions.iterdir() if p.is_dir()) == list(ACTIONS)
    assert (actions / MANIFEST_NAME).is_file()
    again = generate_action_dataset(tmp_path / "again", "smoke")
    assert again["synthetic"] is True and again["labels"] == list(ACTIONS)
    for f in again["files"]:
        a, b = (np.load(r / f["path"], allow_pickle=False) for r in (actions, tmp_path / "again"))
        assert all(np.array_equal(a[k], b[k]) for k in a.files)


def test_synthetic_actions_are_distinct(actions):
    data = read_labelled(actions, MannequinBody(), progress=False)
    stats = {}
    for rec in data.train + data.test:
        j = rec.joints
        up = j[..., 1]
        speed = np.linalg.norm(np.diff(j[:, 0, [0, 2]], axis=0), axis=-1).mean() * 30
        feet = up[:, [10, 11]].max()
        pelvis_rise = up[:, 0].max() - np.median(up[:, 0])
        hands = (up[:, [20, 21]] - up[:, [16, 17]]).max()  # wrist above shoulder height
        stats.setdefault(rec.subset, []).append((speed, feet, pelvis_rise, hands))
    m = {k: np.mean(v, axis=0) for k, v in stats.items()}
    assert m["run"][0] > 1.5 * m["walk"][0] > 0.5  # runs are fast, walks move
    assert m["kick"][0] < 0.3 and m["punch"][0] < 0.3  # strikes on the spot
    assert m["kick"][1] > 0.4 > m["punch"][1]  # a kick lifts a foot high, a punch does not
    assert m["jump"][2] > 0.2  # the pelvis rises in flight
    assert m["punch"][3] > m["walk"][3] + 0.1  # fists come up to the guard


def test_reader_labels_split_and_report(actions, tmp_path):
    data = read_labelled(actions, MannequinBody(), test_fraction=0.5, progress=False)
    assert data.labels == sorted(ACTIONS)
    assert len(data.train) == len(data.test) == 5  # 2 clips per label: one each
    assert {r.subset for r in data.test} == set(ACTIONS)
    assert data.report["rejected"] == [] and data.report["seconds"] > 0
    md = labelled_report_markdown(data.report)
    assert "| kick | 1 |" in md
    write_labelled_store(data, tmp_path / "store")
    store = MotionStore(tmp_path / "store" / "train")
    assert len(store) == 5 and sorted(store.meta["subsets"]) == sorted(ACTIONS)
    # the same seed gives the same split
    again = read_labelled(actions, MannequinBody(), test_fraction=0.5, progress=False)
    assert [r.name for r in again.test] == [r.name for r in data.test]


def test_bad_files_are_skipped_and_reported(actions, tmp_path):
    root = tmp_path / "mine"
    shutil.copytree(actions, root)
    (root / "kick" / "broken.npz").write_bytes(b"garbage")
    short = dict(np.load(root / "walk" / "walk_00.npz", allow_pickle=False))
    short = {k: (v[:3] if v.ndim and v.shape[0] > 16 and k not in ("betas",) else v) for k, v in short.items()}
    np.savez(root / "walk" / "short.npz", **short)
    (root / "stray.npz").write_bytes(b"x")
    data = read_labelled(root, MannequinBody(), progress=False)
    reasons = {r["file"]: r["reason"] for r in data.report["rejected"]}
    assert set(reasons) == {"kick/broken.npz", "walk/short.npz", "stray.npz"}
    assert "too short" in reasons["walk/short.npz"]
    assert data.report["accepted"] == 10
    with pytest.raises(Exception, match="broken.npz"):
        read_labelled(root, MannequinBody(), on_error="raise", progress=False)


def test_empty_label_folder_is_a_clear_error(actions, tmp_path):
    root = tmp_path / "mine"
    shutil.copytree(actions, root)
    (root / "wave").mkdir()
    (root / "wave" / "notes.txt").write_text("no clips yet")
    with pytest.raises(LabelledDataError) as err:
        read_labelled(root, MannequinBody(), progress=False)
    assert "wave" in str(err.value) and "no motion files" in str(err.value) and "\n" not in str(err.value)
    shutil.rmtree(root / "wave")
    for f in (root / "jump").iterdir():
        f.write_bytes(b"garbage")
    with pytest.raises(LabelledDataError, match="no readable clip for label 'jump'"):
        read_labelled(root, MannequinBody(), progress=False)
    with pytest.raises(LabelledDataError, match="not found"):
        read_labelled(tmp_path / "absent", MannequinBody(), progress=False)



def test_the_stage_prepares_a_folder_of_labelled_clips_into_a_store_and_report(actions, tmp_path):
    """primal.stages.data.prepare_labelled_data (stage prepare_actions; adapt.prepare_data): paths
    relative to the repository root it is given, the report naming the data as configured."""
    import json

    from hydra import compose, initialize_config_dir

    from primal.stages.data import prepare_labelled_data

    with initialize_config_dir(str(Path(__file__).resolve().parents[1] / "conf"), version_base="1.3"):
        cfg = compose("adaptation", overrides=["profile=smoke", f"adapt.data_root={actions}",
                                               "adapt.store_dir=labelled", "adapt.data_report_dir=reports/labelled"])
    report = prepare_labelled_data(cfg, tmp_path)
    assert report["synthetic"] is False and report["root"] == str(actions) and report["accepted"] == 10
    assert report["data"] == f"labelled mocap from {actions}" and report["profile"] == "smoke"
    assert set(MotionStore(tmp_path / "labelled" / "train").meta["subsets"]) == set(ACTIONS)
    assert json.loads((tmp_path / "reports/labelled/data_report.json").read_text())["accepted"] == 10
    assert "| kick |" in (tmp_path / "reports/labelled/data_report.md").read_text()
