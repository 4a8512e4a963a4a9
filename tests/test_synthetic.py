"""The synthetic default dataset: determinism, AMASS layout, and physical plausibility.

Plausibility is checked on the files as written: each is read back with ``np.load``, converted
Z-up -> Y-up with ``zup_to_yup`` and posed with the body model's FK, independently of the generator.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from primal.data.coords import zup_to_yup
from primal.data.synthetic import (FRAME_RATES, KINDS, MANIFEST_NAME, MIN_SECONDS, PROFILES, TEST_SUBSETS,
                                   TRAIN_SUBSETS, amass_arrays, generate_dataset, generate_sequence, sample_betas)
from primal.data.synthetic.plans import BRISK, WALK, _plan

AMASS_KEYS = {"poses", "root_orient", "pose_body", "pose_hand", "pose_jaw", "pose_eye", "trans", "betas",
              "num_betas", "gender", "surface_model_type", "mocap_frame_rate"}
SHAPES = {"root_orient": 3, "pose_body": 63, "pose_hand": 90, "pose_jaw": 3, "pose_eye": 6, "trans": 3, "poses": 165}
SIZES = {"CMU": 3, "BMLmovi": 2, "ACCAD": 1, "HumanEva": 2, "SFU": 2}   # 10 files: every kind, every rate
SECONDS = 14.0
FEET = (10, 11)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("synthetic")
    manifest = generate_dataset(root, SIZES, seconds=SECONDS, seed=3)
    return root, manifest


@pytest.fixture(scope="module")
def clips(dataset, body):
    """Every file read back: (manifest entry, fps, Y-up joints (T, 22, 3))."""
    root, manifest = dataset
    out = []
    for entry in manifest["files"]:
        with np.load(root / entry["path"]) as d:
            fps = float(d["mocap_frame_rate"])
            betas = torch.as_tensor(d["betas"][:10], dtype=torch.float32)
            pelvis = body.pelvis_rest(betas).double().numpy()
            root_orient, trans = zup_to_yup(d["root_orient"], d["trans"], pelvis)
            with torch.no_grad():
                joints = body.joints(betas, torch.as_tensor(trans, dtype=torch.float32),
                                     torch.as_tensor(root_orient, dtype=torch.float32),
                                     torch.as_tensor(d["pose_body"], dtype=torch.float32)).numpy()
        out.append((entry, fps, joints))
    return out


def _times(joints: np.ndarray, fps: float) -> np.ndarray:
    return np.arange(joints.shape[0]) / fps


def _mask(t: np.ndarray, segments: list[dict], types: tuple[str, ...], margin: float = 0.0) -> np.ndarray:
    m = np.zeros(t.shape, bool)
    for s in segments:
        if s["type"] in types:
            m |= (t >= s["start"] + margin) & (t < s["end"] - margin)
    return m


def skating_fraction(joints: np.ndarray, fps: float) -> float:
    """docs/evaluation.md ASR: frames where both feet are below 5 cm and both move faster than 0.15 m/s."""
    feet = joints[:, FEET]                                                  # (T, 2, 3)
    speed = np.linalg.norm(np.diff(feet[..., [0, 2]], axis=0), axis=-1) * fps   # (T-1, 2)
    low = feet[1:, :, 1] < 0.05
    return float((low.all(1) & (speed > 0.15).all(1)).mean())


# ---------------------------------------------------------------------------------------------
# determinism

def test_same_seed_same_arrays_with_any_number_of_workers(tmp_path):
    sizes = {"CMU": 2, "HumanEva": 1}                                       # walk, run, turn
    a = generate_dataset(tmp_path / "a", sizes, seconds=4.5, seed=11)
    b = generate_dataset(tmp_path / "b", sizes, seconds=4.5, seed=11, workers=2)   # two processes
    c = generate_dataset(tmp_path / "c", sizes, seconds=4.5, seed=12)
    assert [f["path"] for f in a["files"]] == [f["path"] for f in b["files"]]
    differs = False
    for fa in a["files"]:
        with np.load(tmp_path / "a" / fa["path"]) as da, np.load(tmp_path / "b" / fa["path"]) as db, \
                np.load(tmp_path / "c" / fa["path"]) as dc:
            assert set(da.files) == set(db.files)
            for k in da.files:
                assert da[k].dtype == db[k].dtype and da[k].tobytes() == db[k].tobytes(), (fa["path"], k)
            differs |= da["trans"].tobytes() != dc["trans"].tobytes()
    assert differs, "a different seed must give different motions"
    # the manifest on disk is deterministic too (no timings or paths inside)
    assert (tmp_path / "a" / MANIFEST_NAME).read_bytes() == (tmp_path / "b" / MANIFEST_NAME).read_bytes()


def test_regenerating_replaces_the_folder(tmp_path):
    out = tmp_path / "data"
    generate_dataset(out, {"CMU": 2, "SFU": 1}, seconds=MIN_SECONDS, seed=0)
    generate_dataset(out, {"CMU": 1}, seconds=MIN_SECONDS, seed=0)
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*.npz")) == ["CMU/subject_01/walk_00_stageii.npz"]


# ---------------------------------------------------------------------------------------------
# layout

def test_layout_keys_shapes_dtypes(dataset):
    root, manifest = dataset
    subsets = {p.name for p in root.iterdir() if p.is_dir()}
    assert subsets == set(SIZES) and {"HumanEva", "SFU"} <= subsets
    files = sorted(root.rglob("*.npz"))
    assert len(files) == sum(SIZES.values()) == manifest["num_files"]
    rates = set()
    for path in files:
        rel = path.relative_to(root)
        assert len(rel.parts) == 3 and rel.parts[0] in SIZES                  # <Subset>/<subject>/<seq>.npz
        with np.load(path, allow_pickle=False) as d:
            assert set(d.files) == AMASS_KEYS, path
            t = d["trans"].shape[0]
            for k, w in SHAPES.items():
                assert d[k].shape == (t, w) and d[k].dtype == np.float64, (path, k)
            assert d["betas"].shape == (16,) and d["betas"].dtype == np.float64
            assert np.all(d["betas"][10:] == 0) and np.abs(d["betas"][:10]).max() <= 2.0
            assert int(d["num_betas"]) == 16
            assert str(d["gender"]) == "neutral" and str(d["surface_model_type"]) == "smplx"
            fps = float(d["mocap_frame_rate"])
            rates.add(fps)
            assert t == round(SECONDS * fps)
            p = d["poses"]
            np.testing.assert_array_equal(p[:, :3], d["root_orient"])
            np.testing.assert_array_equal(p[:, 3:66], d["pose_body"])
            assert not p[:, 66:].any() and not d["pose_hand"].any() and not d["pose_jaw"].any() \
                and not d["pose_eye"].any()
            assert np.isfinite(p).all() and np.isfinite(d["trans"]).all()
    assert rates == set(FRAME_RATES)


def test_manifest(dataset):
    root, manifest = dataset
    on_disk = json.loads((root / MANIFEST_NAME).read_text())
    assert on_disk["synthetic"] is True and "AMASS" in on_disk["note"]
    assert set(on_disk["test_subsets"]) == set(TEST_SUBSETS) & set(SIZES)
    assert {f["kind"] for f in on_disk["files"]} == set(KINDS)
    for f in on_disk["files"]:
        assert (root / f["path"]).is_file()
        assert f["split"] == ("test" if f["subset"] in TEST_SUBSETS else "train")
        segs = f["segments"]
        assert segs[0]["start"] == 0 and abs(segs[-1]["end"] - f["seconds"]) < 1e-6
    assert manifest["generation_seconds"] > 0


def test_profiles():
    assert set(PROFILES) >= {"smoke", "cpu"}
    for prof in PROFILES.values():
        assert set(TEST_SUBSETS) <= set(prof.sequences) and set(prof.sequences) - set(TEST_SUBSETS)
        assert set(prof.sequences) <= set(TRAIN_SUBSETS) | set(TEST_SUBSETS)
    smoke, cpu = PROFILES["smoke"], PROFILES["cpu"]
    assert sum(smoke.sequences.values()) <= 8 and smoke.seconds[1] <= 8
    train = sum(k for name, k in cpu.sequences.items() if name not in TEST_SUBSETS)
    assert train * sum(cpu.seconds) / 2 >= 3 * 3600                         # at least 3 h of training motion
    assert cpu.subjects * len(TRAIN_SUBSETS) >= train / 5                   # many body shapes


def test_one_count_for_every_subset():
    from primal.data.synthetic.dataset import _resolve_sizes
    sizes, secs, _ = _resolve_sizes(3, 12.0)
    assert sizes == {s: 3 for s in TRAIN_SUBSETS + TEST_SUBSETS} and secs == (12.0, 12.0)


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="profile"):
        generate_dataset(tmp_path / "x", "huge")
    with pytest.raises(ValueError, match="kind"):
        generate_dataset(tmp_path / "x", {"CMU": 1}, kinds=("breakdance",))
    with pytest.raises(ValueError, match="seconds"):
        generate_dataset(tmp_path / "x", {"CMU": 1}, seconds=1.0)
    assert not (tmp_path / "x").exists()


def test_z_up_round_trip(body):
    """The file's Z-up root/translation convert back to exactly the generated Y-up motion."""
    rng = np.random.default_rng(0)
    betas = sample_betas(rng)
    seq = generate_sequence("walk", 5.0, 30.0, betas, rng, body=body)
    d = amass_arrays(seq, body)
    pelvis = body.pelvis_rest(torch.as_tensor(betas[:10], dtype=torch.float32)).double().numpy()
    root, trans = zup_to_yup(d["root_orient"], d["trans"], pelvis)
    np.testing.assert_allclose(trans, seq.transl, atol=1e-9)
    from scipy.spatial.transform import Rotation
    rel = Rotation.from_rotvec(root).inv() * Rotation.from_rotvec(seq.root_orient)
    assert rel.magnitude().max() < 1e-9
    # Z-up really: the body stands along +z in the file
    assert np.median(d["trans"][:, 2] + pelvis[2]) > 0.7


def test_reader_accepts_the_files(dataset, body):
    loading = pytest.importorskip("primal.data.loading")
    root, manifest = dataset
    for entry in manifest["files"][:4]:
        m = loading.load_motion(root / entry["path"], body, fps=30.0)
        assert m.source_fps == entry["fps"] and m.num_frames >= int(SECONDS * 30) - 1


# ---------------------------------------------------------------------------------------------
# plausibility (files read back, FK with the body model)

def test_floor_contact_and_no_penetration(clips):
    for entry, fps, joints in clips:
        low = joints[..., 1].min(1)                                          # lowest of the 22 joints
        assert low.min() > -0.02, entry["path"]
        t = _times(joints, fps)
        ground = ~_mask(t, entry["segments"], ("jump",))
        assert np.median(low[ground]) < 0.05, entry["path"]
        # the contact joints themselves reach the floor (lowest ankle/foot joint)
        assert np.median(joints[ground][:, (7, 8, 10, 11), 1].min(1)) < 0.05


def test_no_foot_skating_when_walking(clips):
    walks = [(e, f, j) for e, f, j in clips if e["kind"] in ("walk", "turn")]
    assert walks
    for entry, fps, joints in walks:
        assert skating_fraction(joints, fps) < 0.05, entry["path"]
    # and across all kinds (running, jumps, transitions) it stays small
    assert max(skating_fraction(j, f) for _, f, j in clips) < 0.05


def test_standing_pelvis_height(clips):
    n = 0
    for entry, fps, joints in clips:
        idle = _mask(_times(joints, fps), entry["segments"], ("idle",), margin=0.7)
        if idle.sum() < fps * 0.3:
            continue
        h = joints[idle, 0, 1]
        assert 0.8 < h.min() and h.max() < 1.1, entry["path"]
        n += 1
    assert n >= 3


def test_walking_speed_matches_request(clips):
    checked = []
    for entry, fps, joints in clips:
        t = _times(joints, fps)
        for s in entry["segments"]:
            if s["type"] != "walk" or s["yaw_rate"] != 0 or s["end"] - s["start"] < 3.0:
                continue
            m = np.flatnonzero((t >= s["start"] + 1.0) & (t < s["end"] - 1.0))
            p = joints[m, 0][:, (0, 2)]
            speed = np.linalg.norm(p[-1] - p[0]) / ((m[-1] - m[0]) / fps)
            checked.append((s["speed"], speed))
            assert abs(speed / s["speed"] - 1) < 0.2, (entry["path"], s, speed)
    assert len(checked) >= 3
    speeds = [c[0] for c in checked]
    assert min(speeds) >= 0.4 and max(speeds) <= 2.0          # walks 0.5-2.0 m/s, backwards 0.4-1.0


def test_running_is_fast_and_has_flight(clips):
    runs = [(e, f, j) for e, f, j in clips if e["kind"] == "run"]
    assert runs
    for entry, fps, joints in runs:
        t = _times(joints, fps)
        for s in entry["segments"]:
            if s["type"] != "run" or s["end"] - s["start"] < 3.0:
                continue
            m = (t >= s["start"] + 1.0) & (t < s["end"] - 1.0)
            p = joints[m, 0][:, (0, 2)]
            path = np.linalg.norm(np.diff(p, axis=0), axis=1).sum() / (m.sum() / fps)
            assert 2.0 < path < 5.0 and abs(path / s["speed"] - 1) < 0.2, (entry["path"], s, path)
            feet_low = joints[m][:, FEET, 1].min(1)
            assert (feet_low > 0.03).mean() > 0.1                              # both feet off the floor


def test_jumps_fly(clips):
    jumps = [(e, f, j) for e, f, j in clips if any(s["type"] == "jump" for s in e["segments"])]
    assert jumps
    for entry, fps, joints in jumps:
        t = _times(joints, fps)
        low = joints[..., 1].min(1)
        for s in entry["segments"]:
            if s["type"] != "jump":
                continue
            flight = (t >= s["takeoff"]) & (t < s["landing"])
            assert (low[flight] > 0.05).any(), (entry["path"], s)
            # ballistic: apex rise of the pelvis ~ g T^2 / 8 above take-off
            pel = joints[:, 0, 1]
            i0 = np.flatnonzero(flight)[0]
            rise = pel[flight].max() - pel[i0]
            expect = 9.81 * s["flight_time"] ** 2 / 8
            assert 0.5 * expect < rise < 1.5 * expect, (rise, expect)


def test_backward_segments_walk_backwards_at_the_requested_speed():
    from primal.body.rotations import aa_to_mat

    checked = 0
    for seed in range(12):
        rng = np.random.default_rng(seed)
        seq = generate_sequence("walk", 30.0, 30.0, sample_betas(rng), rng)
        facing = aa_to_mat(torch.from_numpy(seq.root_orient)).numpy()[:, :, 2]   # the body's forward axis
        along = (np.diff(seq.transl, axis=0) * 30.0 * facing[1:]).sum(1)        # m/s along it
        for s in seq.segments:
            if s.backward and s.end - s.start > 2.0:
                m = slice(int(s.start * 30) + 15, int(s.end * 30) - 15)
                assert along[m].mean() < 0 and abs(-along[m].mean() / s.speed - 1) < 0.25, (seed, s)
                checked += 1
    assert checked >= 2


def test_plans_keep_their_pace_over_the_range():
    """Successive walks of a sequence stay near each other's pace; over many sequences the paces span the range,
    and a sequence that runs walks briskly."""
    ratios, firsts, brisk = [], [], []
    for i in range(300):
        kind = ("walk", "turn", "run", "mixed")[i % 4]
        walks = [s.speed for s in _plan(kind, 30.0, np.random.default_rng(i)) if s.type == "walk" and not s.backward]
        if kind in ("run", "mixed"):
            brisk += walks
            continue
        firsts.append(walks[0])
        ratios += [b / a for a, b in zip(walks, walks[1:])]
    ratios = np.asarray(ratios)
    assert len(ratios) > 200 and (np.maximum(ratios, 1 / ratios) > 2).mean() < 0.1   # renewals only
    assert np.median(np.abs(np.log(ratios))) < 0.15                                  # drift of ~10 %
    assert min(firsts) < WALK[0] + 0.1 and max(firsts) > WALK[1] - 0.1
    assert min(brisk) >= BRISK[0] and max(brisk) <= BRISK[1]


def test_walking_scripts_also_set_off_forward_mid_way():
    """Starts from standing happen inside a sequence too, not only at its opening: a mid-script standstill is
    followed by a forward walk in most walking scripts, at the sequence's pace."""
    mid_starts, scripts = [], 0
    for i in range(200):
        kind = ("walk", "turn", "run", "mixed")[i % 4]
        segs = _plan(kind, 30.0, np.random.default_rng(i))
        scripts += 1
        for prev, s in zip(segs[1:-1], segs[2:]):
            if prev.type == "idle" and s.type == "walk" and not s.backward:
                mid_starts.append(s.speed)
    assert len(mid_starts) > 0.5 * scripts
    assert np.median(mid_starts) > 1.0          # brisk starts, not the idle kind's shuffles


def test_the_trunk_leans_ahead_to_speed_up_and_back_to_slow_down():
    """At the same slow pace, a walk that is speeding up leans its trunk further forward than one slowing down,
    so that one pose tells the two apart."""
    from scipy.ndimage import gaussian_filter1d

    up, down = [], []
    for seed in range(8):
        rng = np.random.default_rng(seed)
        seq = generate_sequence("walk", 30.0, 30.0, sample_betas(rng), rng)
        v = gaussian_filter1d(np.r_[0.0, np.linalg.norm(np.diff(seq.transl[:, :2], axis=0), axis=1) * 30.0], 5)
        a = np.gradient(v) * 30.0
        flexion = np.degrees(seq.body_pose[:, [2, 5, 8], 0].sum(1))     # spine1-3 about x, forward positive
        slow = (v > 0.3) & (v < 0.9)
        up.append(flexion[slow & (a > 0.3)])
        down.append(flexion[slow & (a < -0.3)])
    up, down = np.concatenate(up), np.concatenate(down)
    assert len(up) > 100 and len(down) > 100
    assert up.mean() - down.mean() > 3.0
