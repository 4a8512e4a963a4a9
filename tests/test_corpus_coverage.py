"""The corpus's rotation range (primal.data.prepare: the data report's ``corpus``) and the coverage of real
clips by it (primal.diagnostics.corpus_coverage, pipelines/corpus_coverage.py), on fakes."""
from __future__ import annotations

import ast
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

import primal.diagnostics.corpus_coverage as coverage
import primal.diagnostics.normaliser_reach as normaliser_reach
from fakes import diagnostics_config, diagnostics_workspace, smooth_motion
from primal.body.models import MannequinBody
from primal.body.skeleton import JOINT_NAMES
from primal.data.prepare import (RANGE_DEFINITION, build_report, inside_range, joint_ranges, prepare_store,
                                 report_markdown, rotation_vectors)
from primal.data.store import MotionStore, SequenceRecord
from primal.io.export import write_amass_npz
from primal.io_utils import file_sha256, folder_sha256
from primal.motion.layout import LAYOUT

ROOT = Path(__file__).resolve().parents[1]
KNEE = JOINT_NAMES.index("left_knee")


def knee_pose(degrees_x, degrees_y=0.0) -> np.ndarray:
    """Store poses (F, 22, 3): the left knee rotated about x (and y) by the given angles, every other joint at rest."""
    x = np.atleast_1d(np.asarray(degrees_x, np.float64))
    pose = np.zeros((len(x), 22, 3))
    pose[:, KNEE, 0] = np.radians(x)
    pose[:, KNEE, 1] = np.radians(degrees_y)
    return pose


def test_rotation_vectors_wrap_into_half_a_turn():
    v = np.array([[np.radians(270), 0, 0], [0, np.radians(360), 0], [0, 0, np.radians(90)], [0, 0, 0]])
    np.testing.assert_allclose(np.degrees(rotation_vectors(v)), [[-90, 0, 0], [0, 0, 0], [0, 0, 90], [0, 0, 0]],
                               atol=1e-9)


def test_joint_ranges_and_frames_inside_them():
    ranges = joint_ranges(knee_pose(np.linspace(0.0, 40.0, 201)))
    knee = ranges["left_knee"]
    assert knee["angle_limit_deg"] == pytest.approx(np.percentile(np.linspace(0, 40, 201), 99.5))
    assert knee["angle_max_deg"] == pytest.approx(40.0)
    np.testing.assert_allclose(knee["box_lo_deg"], [0.2, 0, 0], atol=1e-9)
    np.testing.assert_allclose(knee["box_hi_deg"], [39.8, 0, 0], atol=1e-9)
    assert ranges["head"] == {"angle_limit_deg": 0.0, "angle_max_deg": 0.0, "box_lo_deg": [0.0] * 3,
                              "box_hi_deg": [0.0] * 3}
    assert list(ranges) == list(JOINT_NAMES[1:]) and joint_ranges(np.zeros((0, 22, 3))) == {}
    # 20 deg about x: inside; + 1 deg about y: within the angle limit, outside the box; 50 deg: outside both
    r = inside_range(np.concatenate([knee_pose(20.0), knee_pose(20.0, 1.0), knee_pose(50.0)]), ranges)
    j = KNEE - 1
    assert r["inside"][:, j].tolist() == [True, False, False]
    assert r["angle"][:, j].tolist() == [True, True, False] and r["box"][:, j].tolist() == [True, False, False]
    assert r["inside"][:, JOINT_NAMES.index("head") - 1].all()  # at rest, as in the corpus


def record(name: str, subset: str, pose: np.ndarray) -> SequenceRecord:
    f = len(pose)
    return SequenceRecord(name, subset, np.zeros((f, 3), np.float32), pose.astype(np.float32),
                          np.zeros((f, 22, 3), np.float32), np.zeros(16, np.float32), 30.0)


def test_the_report_only_gains_the_corpus_key_and_lines():
    splits = {"train": [record("CMU/a", "CMU", knee_pose(np.linspace(0, 40, 1800)))],
              "test": [record("SFU/b", "SFU", knee_pose(np.full(90, 10.0)))]}
    report = build_report(Path("raw"), splits, [], Counter(), Counter(), 30.0)
    assert set(report) == {"root", "fps", "accepted", "rejected_count", "frames", "hours", "subsets", "source_fps",
                           "excluded_subsets", "notes", "rejected", "corpus"}
    c = report["corpus"]
    assert (c["split"], c["sequences"], c["frames"], c["minutes"]) == ("train", 1, 1800, 1.0)
    assert c["definition"] == RANGE_DEFINITION and "99.5th percentile" in RANGE_DEFINITION
    assert (c["angle_percentile"], c["box_percentiles"]) == (99.5, [0.5, 99.5]) and len(c["joints"]) == 21
    assert c["joints"]["left_knee"]["angle_max_deg"] == 40.0 and c["joints"]["left_knee"]["box_hi_deg"][1] == 0.0
    json.dumps(report)  # JSON-ready
    old = report_markdown({k: v for k, v in report.items() if k != "corpus"})
    md = report_markdown(report)
    assert md.startswith(old.rstrip("\n")) and "Training motion: 1.00 min (1 sequences, 1800 frames at 30 fps)" in md
    assert "| left_knee | 39.8 | 40.0 | [0.2, 39.8] | [0.0, 0.0] | [0.0, 0.0] |" in md


def test_prepare_reports_the_ranges_of_the_store_it_writes(tmp_path):
    body = MannequinBody()
    for subset, seed in (("CMU", 1), ("CMU", 2), ("SFU", 3)):
        transl, pose, betas = smooth_motion(45, seed)
        write_amass_npz(tmp_path / "raw" / subset / "s" / f"seq{seed}.npz", transl, pose, betas, body)
    report = prepare_store(tmp_path / "raw", tmp_path / "store", body, ["CMU"], ["SFU"], progress=False)
    train = MotionStore(tmp_path / "store" / "train")
    c = report["corpus"]
    assert (c["sequences"], c["frames"]) == (2, train.num_frames) and train.num_frames == 90
    for joint, r in joint_ranges(np.asarray(train.pose)).items():
        assert c["joints"][joint]["angle_limit_deg"] == pytest.approx(r["angle_limit_deg"], abs=0.006)
        np.testing.assert_allclose(c["joints"][joint]["box_lo_deg"], r["box_lo_deg"], atol=0.006)


# --- the coverage diagnostic -----------------------------------------------------------------------
def test_the_config_block_reuses_the_real_seeds_clips_and_the_ard_reference():
    cfg = diagnostics_config()
    c = cfg.diagnostics.corpus_coverage
    assert c.clips_dir == cfg.diagnostics.real_seeds.clips_dir and c.clips is None and c.target == 0.95
    assert (c.max_poses, c.candidates) == (cfg.eval.ard.max_poses, cfg.eval.ard.candidates) == (2000, 32)
    assert c.out_dir == "reports/diagnostics/corpus_coverage"


def test_the_entry_point_calls_one_library_function():
    text = (ROOT / "pipelines" / "corpus_coverage.py").read_text()
    imported = {n.module for n in ast.walk(ast.parse(text)) if isinstance(n, ast.ImportFrom)}
    assert imported == {"pathlib", "omegaconf", "primal.diagnostics"} and "corpus_coverage.run(cfg, ROOT)" in text
    assert len(text.splitlines()) <= 30


def test_without_clips_it_says_why_in_one_line_and_writes_nothing(tmp_path, capsys):
    ws = diagnostics_workspace(tmp_path)
    coverage.run(diagnostics_config("diagnostics.corpus_coverage.clips_dir=no/such/clips"), ws)
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "no/such/clips" in out[0] and "not found" in out[0]
    assert not (ws / "reports" / "diagnostics").exists()


def write_clips(clips: Path) -> None:
    """inside.npz: the first training sequence at half its rotations (60 frames, inside every range);
    outside.npz: every body joint turned 150 deg about x (20 frames, outside); broken.bvh: unreadable."""
    body = MannequinBody()
    transl, pose, betas = smooth_motion(60, 0)  # write_fake_store's first training sequence
    half = pose.copy()
    half[:, 1:] *= 0.5
    write_amass_npz(clips / "inside.npz", transl, half, betas, body)
    far = pose[:20].copy()
    far[:, 1:] = [np.radians(150), 0, 0]
    write_amass_npz(clips / "outside.npz", transl[:20], far, betas, body)
    (clips / "broken.bvh").write_text("not a BVH file\n")


def test_coverage_of_fake_clips_tables_and_manifest(tmp_path):
    ws = diagnostics_workspace(tmp_path)
    write_clips(tmp_path / "clips")
    coverage.run(diagnostics_config(f"diagnostics.corpus_coverage.clips_dir={tmp_path / 'clips'}"), ws)
    out = ws / "reports" / "diagnostics" / "corpus_coverage"
    assert {p.name for p in out.iterdir()} == {"coverage.md", "coverage.csv", "coverage.json", "manifest.json"}
    report = json.loads((out / "coverage.json").read_text())
    assert report["clips"] == {"inside.npz": 60, "outside.npz": 20} and report["real_frames"] == 80
    assert [r["clip"] for r in report["rejected"]] == ["broken.bvh"]
    assert len(report["joints"]) == 21 and not report["passes"] and len(report["failing_joints"]) == 21
    for r in report["joints"]:
        assert r["real_inside"] == pytest.approx(0.75) and r["worst_clips"] == ["outside.npz"]
        assert r["worst_clip_inside"] == 0.0 and r["train_inside"] >= 0.965 and not r["passes"]
    assert [r["joint"] for r in report["joints"]] == list(JOINT_NAMES[1:])  # a tie: skeleton order
    store = MotionStore(ws / "store" / "train")
    assert report["corpus"]["ranges"] == joint_ranges(np.asarray(store.pose)) and report["corpus"]["sequences"] == 3
    rows = {r["set"]: r for r in report["nearest_pose"]["rows"]}
    assert list(rows) == [coverage.TEST_LABEL, coverage.REAL_LABEL, "inside.npz", "outside.npz"]
    assert rows[coverage.TEST_LABEL]["frames"] == 180 and rows["outside.npz"]["p50_deg"] > 90
    assert rows["inside.npz"]["p99_deg"] < rows["outside.npz"]["p50_deg"]
    assert report["nearest_pose"]["unit"] == "deg/joint" and report["nearest_pose"]["reference"]["reference_poses"] == 180
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["clips"] == {n: file_sha256(tmp_path / "clips" / n) for n in ("broken.bvh", "inside.npz", "outside.npz")}
    assert manifest["stores"]["train"] == {"path": "store/train", "sha256": folder_sha256(ws / "store" / "train")}
    md = (out / "coverage.md").read_text()
    assert "Profile: smoke" in md and "embedded synthetic (not AMASS)" in md and RANGE_DEFINITION in md
    assert "Target: at least 95% of the real frames inside the range for every body joint; 0 of 21 joints pass" in md
    assert "| left_hip |" in md and "| fail |" in md and "broken.bvh" in md and coverage.TEST_LABEL in md
    csv = (out / "coverage.csv").read_text()
    assert "Real frames inside" in csv and csv.count("\nleft_hip,") == 1
    reach = report["normaliser"]
    assert [g["group"] for g in reach["groups"]] == list(normaliser_reach.GROUPS)
    assert reach["windows"] == {"inside.npz": (60 - 16) // 4 + 1, "outside.npz": 2} and reach["target"] == 10.0
    assert reach["max_abs_z"] == max(g["max_abs_z"] for g in reach["groups"]) > 0
    assert "How far real states reach in the normaliser's units" in md and "| velocities |" in md


def test_z_reach_names_the_worst_channel_and_clip():
    norm = normaliser_reach.fitted_normalizer(torch.zeros(LAYOUT.dim), torch.ones(LAYOUT.dim))  # above every floor
    calm, wild = torch.zeros(2, 15, LAYOUT.dim), torch.zeros(1, 15, LAYOUT.dim)
    wild[0, 3, LAYOUT.vels.start + 3 * 10 + 1] = -12.5          # left_foot's vertical velocity
    r = normaliser_reach.z_reach({"calm.npz": calm, "wild.bvh": wild}, norm)
    vel = {g["group"]: g for g in r["groups"]}["velocities"]
    assert vel["max_abs_z"] == 12.5 and vel["clip"] == "wild.bvh" and vel["channel"] == "vels.left_foot.y"
    assert vel["floor"] == normaliser_reach.STD_FLOORS["velocities"] and vel["unit"] == "m/frame"
    assert r["max_abs_z"] == 12.5 and not r["passes"] and r["windows"] == {"calm.npz": 2, "wild.bvh": 1}
    assert normaliser_reach.channel_name(LAYOUT.rot6d.start + 6 * 13 + 2) == "rot6d.left_collar[2]"
    assert normaliser_reach.channel_name(1) == "transl.y"
    low = normaliser_reach.fitted_normalizer(torch.zeros(LAYOUT.dim), torch.full((LAYOUT.dim,), 1e-4))
    assert all(g["at_floor"] == g["channels"] for g in normaliser_reach.z_reach({}, low)["groups"])  # all floored


def test_clip_states_cut_every_window_as_training_does():
    from primal.data.clip import Motion

    transl, pose, betas = smooth_motion(40, 0)
    m = Motion(transl, pose[:, 0], pose[:, 1:], betas, 30.0)
    x = normaliser_reach.clip_states(m, MannequinBody(), 15)
    assert x.shape == ((40 - 16) // 4 + 1, 15, LAYOUT.dim) and torch.isfinite(x).all()
    short = Motion(transl[:10], pose[:10, 0], pose[:10, 1:], betas, 30.0)
    assert normaliser_reach.clip_states(short, MannequinBody(), 15).shape == (0, 15, LAYOUT.dim)


def test_a_lower_target_passes_and_a_clip_list_is_read_as_given(tmp_path):
    ws = diagnostics_workspace(tmp_path)
    write_clips(tmp_path / "clips")
    coverage.run(diagnostics_config(f"diagnostics.corpus_coverage.clips_dir={tmp_path / 'clips'}",
                                    "diagnostics.corpus_coverage.clips=[inside.npz,outside.npz,missing.smpl]",
                                    "diagnostics.corpus_coverage.target=0.7"), ws)
    report = json.loads((ws / "reports/diagnostics/corpus_coverage/coverage.json").read_text())
    assert report["passes"] and report["failing_joints"] == [] and [r["clip"] for r in report["rejected"]] == ["missing.smpl"]


def test_real_clips_are_read_by_the_projects_readers(mocap_dir):
    names = coverage.clip_names(mocap_dir, None)
    poses, rejected = coverage.read_clips(mocap_dir, names, MannequinBody())
    assert poses and len(poses) + len(rejected) == len(names)
    for pose in poses.values():
        assert pose.ndim == 3 and pose.shape[1:] == (22, 3) and np.isfinite(pose).all()
