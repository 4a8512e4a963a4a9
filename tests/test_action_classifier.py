"""The R-precision action classifier (docs/adaptation.md#r-precision): features, windows, training, files."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from primal.body.skeleton import JOINT_NAMES, LEFT_HIP, RIGHT_HIP
from primal.eval.action_classifier import (FORMAT, MIRROR, ActionClassifier, ClassifierFileError,
                                           canonical_joint_features, load_classifier, mirror_features,
                                           predict_probs, r_precision, save_classifier, train_classifier,
                                           windows_of)
from primal.eval.metrics import facing_directions
from test_checkpoint import safe_refusal

SMALL = dict(window=10, stride=5, batch_size=16, lr=3e-3, d_model=32, depth=2, heads=2, ff=64)


def yaw(deg: float) -> torch.Tensor:
    a = math.radians(deg)
    return torch.tensor([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]],
                        dtype=torch.float64)


def rest_skeleton() -> torch.Tensor:
    """A fixed 22-joint body facing +z (left hip at +x), pelvis 0.9 m up."""
    g = torch.Generator().manual_seed(3)
    j = torch.rand(22, 3, generator=g, dtype=torch.float64) * 0.4 - 0.2
    j[:, 1] += 1.0
    j[0] = torch.tensor([0.0, 0.9, 0.0])
    j[LEFT_HIP], j[RIGHT_HIP] = torch.tensor([0.1, 0.85, 0.0]), torch.tensor([-0.1, 0.85, 0.0])
    return j


def clip(moving: bool, heading_deg: float, start, frames: int = 60, seed: int = 0) -> torch.Tensor:
    """(frames, 22, 3): a body standing still (jittering) or walking forward at 1.5 m/s."""
    g = torch.Generator().manual_seed(seed)
    body = rest_skeleton() + 0.01 * torch.randn(frames, 22, 3, generator=g, dtype=torch.float64)
    if moving:
        body[..., 2] += 1.5 * torch.arange(frames, dtype=torch.float64)[:, None] / 30.0
    return (body @ yaw(heading_deg).T + torch.tensor([start[0], 0.0, start[1]], dtype=torch.float64)).float()


def two_class_data(n: int, seed: int) -> tuple[list[torch.Tensor], list[int]]:
    rng = np.random.default_rng(seed)
    clips, labels = [], []
    for i in range(n):
        label = i % 2
        clips.append(clip(bool(label), float(rng.uniform(0, 360)), rng.uniform(-3, 3, 2), seed=seed * 100 + i))
        labels.append(label)
    return clips, labels


def test_features_invariant_to_yaw_and_horizontal_shift():
    g = torch.Generator().manual_seed(0)
    joints = (rest_skeleton() + 0.05 * torch.randn(3, 20, 22, 3, generator=g, dtype=torch.float64))
    joints[..., 2] += torch.linspace(0, 1, 20, dtype=torch.float64)[:, None]
    moved = joints @ yaw(73.0).T + torch.tensor([2.5, 0.0, -1.25], dtype=torch.float64)
    f, f_moved = canonical_joint_features(joints), canonical_joint_features(moved)
    assert f.shape == (3, 20, 66) and f.dtype == torch.float32
    assert torch.allclose(f, f_moved, atol=1e-5)
    j0 = f[:, 0].reshape(3, 22, 3)
    assert torch.allclose(j0[:, 0, [0, 2]], torch.zeros(3, 2), atol=1e-6)        # pelvis x, z at 0
    assert torch.allclose(j0[:, 0, 1], joints[:, 0, 0, 1].float())                 # height kept
    facing = facing_directions(f[:, :1].reshape(3, 1, 22, 3))[:, 0]
    assert torch.allclose(facing, torch.tensor([[0.0, 1.0]] * 3, dtype=facing.dtype), atol=1e-6)  # faces +z


def test_mirror_swaps_sides_and_keeps_facing():
    assert [JOINT_NAMES[i] for i in MIRROR][:3] == ["pelvis", "right_hip", "left_hip"]
    assert sorted(MIRROR) == list(range(22)) and all(MIRROR[MIRROR[i]] == i for i in range(22))
    f = canonical_joint_features(clip(True, 40.0, (1.0, 2.0))[None])
    m = mirror_features(f)
    assert torch.equal(mirror_features(m), f)
    facing = facing_directions(m[:, :1].reshape(1, 1, 22, 3))[0, 0]
    assert torch.allclose(facing, torch.tensor([0.0, 1.0], dtype=facing.dtype), atol=1e-6)


def test_windows_shapes_and_too_short():
    joints = torch.randn(2, 23, 22, 3)
    feats, owner = windows_of(joints, 10, 5)       # starts 0, 5, 10 per sequence
    assert feats.shape == (6, 10, 66) and owner.tolist() == [0, 0, 0, 1, 1, 1]
    # each window is canonical on its own first frame
    assert torch.allclose(feats[1], canonical_joint_features(joints[:1, 5:15])[0])
    assert windows_of(joints, 23, 100)[0].shape == (2, 23, 66)
    with pytest.raises(ValueError, match="12 frames.*window of 30"):
        windows_of(torch.randn(1, 12, 22, 3), 30, 5)


def test_same_seed_same_weights():
    clips, labels = two_class_data(4, seed=1)
    a, ha = train_classifier(clips, labels, 2, steps=3, seed=7, **SMALL)
    b, hb = train_classifier(clips, labels, 2, steps=3, seed=7, **SMALL)
    c, _ = train_classifier(clips, labels, 2, steps=3, seed=8, **SMALL)
    sa, sb, sc = a.state_dict(), b.state_dict(), c.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa) and ha["loss"] == hb["loss"]
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)
    assert not a.training and len(ha["loss"]) == 3


@pytest.fixture(scope="module")
def trained():
    clips, labels = two_class_data(8, seed=2)
    clf, history = train_classifier(clips, labels, 2, steps=40, seed=0, **SMALL)
    return clf, history


def test_learns_stationary_vs_walking(trained):
    clf, history = trained
    assert history["train_accuracy"] >= 0.95 and history["windows"] == 8 * 11
    assert np.mean(history["loss"][-5:]) < history["loss"][0]
    clips, labels = two_class_data(6, seed=9)            # new headings and places
    assert r_precision(clf, torch.stack(clips), labels).tolist() == [1.0] * 6
    probs = predict_probs(clf, [clips[0], clips[1][:30]])  # a list of different lengths
    assert probs.shape == (2, 2) and torch.allclose(probs.sum(-1), torch.ones(2))


def test_save_load_round_trip(tmp_path, trained):
    clf, history = trained
    save_classifier(tmp_path / "c.pt", clf, ["idle", "walk"], config={"steps": 40},
                    metrics={"train_accuracy": history["train_accuracy"]})
    payload = torch.load(tmp_path / "c.pt", weights_only=True)   # plain values and tensors only
    assert payload["format"] == FORMAT and payload["labels"] == ["idle", "walk"]
    loaded, meta = load_classifier(tmp_path / "c.pt")
    assert isinstance(loaded, ActionClassifier) and not loaded.training and meta["config"] == {"steps": 40}
    clips, _ = two_class_data(4, seed=5)
    assert torch.equal(predict_probs(loaded, torch.stack(clips)), predict_probs(clf, torch.stack(clips)))


def test_bad_files_are_refused_in_one_line(tmp_path, trained):
    clf, _ = trained
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    torch.save({"format": "x"}, tmp_path / "wrong.pt")
    torch.save({"format": FORMAT, "labels": ["a", "b"]}, tmp_path / "partial.pt")
    torch.save({"format": FORMAT, "x": object()}, tmp_path / "pickled.pt")   # refused, never unpickled
    save_classifier(tmp_path / "good.pt", clf, ["a", "b"])
    payload = torch.load(tmp_path / "good.pt", weights_only=True)
    payload["model"]["d_model"] = 48
    torch.save(payload, tmp_path / "resized.pt")
    cases = {"junk.pt": "not a readable", "absent.pt": "not found", "wrong.pt": "format 'x'",
             "partial.pt": "lacks model, state_dict, config, metrics", "pickled.pt": "refused: the classifier file carries a pickled Python object",
             "resized.pt": "do not fit"}
    for name, reason in cases.items():
        with pytest.raises(ClassifierFileError) as err:
            load_classifier(tmp_path / name)
        msg = str(err.value)
        assert name in msg and reason in msg and "\n" not in msg, msg
        assert isinstance(err.value, ValueError)
        if name == "pickled.pt":
            safe_refusal(msg, name)


# --- the classifier stage's data (primal.stages.classifier) -------------------------------------------------
def test_the_stage_cuts_test_clips_into_chunks_and_skips_clips_shorter_than_the_window(tmp_path):
    from fakes import write_fake_store

    from primal.data.store import MotionStore
    from primal.stages import classifier as stage

    store = MotionStore(write_fake_store(tmp_path / "store", sequences=2, frames=60) / "test")
    clips, labels, notes = stage.train_clips(store, 30)
    assert [len(c) for c in clips] == [60, 60] and labels == ["SFU", "SFU"] and notes == []
    assert stage.train_clips(store, 61)[0] == [] and "shorter than the window: skipped" in stage.train_clips(store, 61)[2][0]
    chunks, labels, notes = stage.test_chunks(store, 25, 10)  # 60 frames: chunks at 0 and 25, the rest dropped
    assert [len(c) for c in chunks] == [25] * 4 and labels == ["SFU"] * 4 and notes == []
    chunks, _, notes = stage.test_chunks(store, 90, 25)  # shorter than a chunk: one chunk of 2 windows
    assert [len(c) for c in chunks] == [50, 50] and "one chunk of 50 frames" in notes[0]
    assert stage.test_chunks(store, 90, 70)[0] == []
    with pytest.raises(SystemExit, match="labelled store not found"):
        stage.open_split(tmp_path / "absent", "train")
    assert stage.synthetic_flag(tmp_path / "absent.json") is None
