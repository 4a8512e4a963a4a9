"""BVH reader: parsing, Euler convention, retargeting onto SMPL-X, real CMU clips, bad files."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from primal.body.models import MannequinBody
from primal.body.skeleton import PARENTS
from primal.data.bvh import parse_bvh, read_bvh
from primal.data.errors import MotionFileError
from primal.data.loading import iter_motion_files, load_motion

from bvh_files import bvh_text

LEAVES = [j for j in range(22) if j not in PARENTS]


@pytest.fixture(scope="module")
def body():
    return MannequinBody()


@pytest.fixture(scope="module")
def clip(body, tmp_path_factory):
    """A BVH in centimetres of the body's own rest skeleton with random rotations, and the truth."""
    rng = np.random.default_rng(0)
    t = 12
    with torch.no_grad():
        rest = body.rest_joints(torch.zeros(1, 10))[0].double().numpy()
    offsets = np.zeros((22, 3))
    offsets[1:] = rest[1:] - rest[list(PARENTS[1:])]
    euler = rng.uniform(-40, 40, (t, 22, 3))
    root_pos = (rest[0] + rng.normal(0, 0.3, (t, 3))) * 100.0
    path = tmp_path_factory.mktemp("bvh") / "clip.bvh"
    path.write_text(bvh_text(offsets * 100.0, root_pos, euler))
    rotmats = Rotation.from_euler("ZYX", euler.reshape(-1, 3), degrees=True).as_matrix().reshape(t, 22, 3, 3)
    with torch.no_grad():
        joints = body.joints_from_rotmats(torch.zeros(t, 10), torch.from_numpy(root_pos / 100.0 - rest[0]),
                                          torch.from_numpy(rotmats)).numpy()
    return path, joints, t


def fk(body, m) -> np.ndarray:
    with torch.no_grad():
        return body.joints(torch.zeros(10), torch.from_numpy(m.transl), torch.from_numpy(m.root_orient),
                           torch.from_numpy(m.body_pose)).numpy()


def test_own_skeleton_round_trips_exactly(body, clip):
    """Euler order, FK, unit inference (cm -> m) and retargeting on a skeleton equal to the body's:
    the SMPL-X joints of the read motion are the BVH's own joint positions."""
    path, joints, t = clip
    m = read_bvh(path, body)
    assert m.num_frames == t and m.fps == pytest.approx(60.0, rel=1e-5) and m.betas.shape == (16,)
    assert "0.01 m per BVH unit" in m.notes[0] and "cmu" in m.notes[0]
    np.testing.assert_allclose(fk(body, m), joints, atol=2e-5)


def test_parse_structure(clip):
    bvh = parse_bvh(clip[0])
    assert bvh.names[0] == "Hips" and len(bvh.names) == 22 and bvh.parents[0] == -1
    assert [len(c) for c in bvh.channels] == [6] + [3] * 21 and bvh.motion.shape == (clip[2], 69)


def test_load_motion_resamples_and_lists_bvh(body, clip):
    m = load_motion(clip[0], body)  # the generic entry point: 60 -> 30 fps
    assert m.fps == 30.0 and m.num_frames == 6 and m.source_fps == pytest.approx(60.0, rel=1e-5)
    assert clip[0] in list(iter_motion_files(clip[0].parent))


def test_real_cmu_clips_are_plausible(body, mocap_dir):
    """Real CMU-skeleton BVH clips: about 0.056 m per unit, the pelvis about 0.9 m high, the lowest
    joint within 6 cm of the floor, and walkers face where they go."""
    files = sorted((mocap_dir / "bvh").glob("*.bvh"))
    assert files
    for f in files:
        m = load_motion(f, body)
        j = fk(body, m)
        assert m.fps == 30.0 and np.isfinite(j).all()
        assert 0.05 < float(m.notes[0].split(" m per BVH unit")[0].split()[-1]) < 0.06
        assert 0.8 < j[:, 0, 1].mean() < 1.0, f.name
        assert abs(j[..., 1].min()) < 0.06, f.name
    walk = fk(body, load_motion(mocap_dir / "bvh/xia_neutral_01_000.bvh", body))
    x = walk[:, 1] - walk[:, 2]
    facing = np.cross(x * [1, 0, 1], [0, 1, 0]).mean(0)
    travel = (walk[-1, 0] - walk[0, 0]) * [1, 0, 1]
    assert np.dot(facing / np.linalg.norm(facing), travel / np.linalg.norm(travel)) > 0.9
    speed = np.linalg.norm(travel) / ((len(walk) - 1) / 30.0)
    assert 0.5 < speed < 2.0


def corrupt(text: str, kind: str) -> str | bytes:
    head, motion = text.split("MOTION")
    lines = motion.strip().splitlines()
    return {
        "empty": "",
        "garbage": b"\x89PNG\r\n\x1a\n\x00\x00binary",
        "no_motion": head,
        "no_hierarchy": "MOTION" + motion,
        "truncated_frames": head + "MOTION\n" + "\n".join(lines[:-3]),
        "short_line": head + "MOTION\n" + "\n".join(lines[:-1] + [" ".join(lines[-1].split()[:-4])]),
        "non_numeric": head + "MOTION\n" + "\n".join(lines[:-1] + [lines[-1].replace(lines[-1].split()[5], "abc", 1)]),
        "nan": head + "MOTION\n" + "\n".join(lines[:-1] + [lines[-1].replace(lines[-1].split()[5], "nan", 1)]),
        "zero_frame_time": head + "MOTION\n" + "\n".join([lines[0], "Frame Time: 0"] + lines[2:]),
        "bad_frames": head + "MOTION\n" + "\n".join(["Frames: many"] + lines[1:]),
        "unbalanced": head.replace("}", "", 1) + "MOTION" + motion,
        "bad_channel": text.replace("Zrotation", "Wrotation", 1),
        "truncated_hierarchy": head[: len(head) // 2] + "MOTION" + motion,
        "unknown_skeleton": text.replace("LeftUpLeg", "Thigh_L"),
    }[kind]


@pytest.mark.parametrize("kind", ["empty", "garbage", "no_motion", "no_hierarchy", "truncated_frames", "short_line",
                                  "non_numeric", "nan", "zero_frame_time", "bad_frames", "unbalanced", "bad_channel",
                                  "truncated_hierarchy", "unknown_skeleton"])
def test_bad_files_raise_one_line_errors(body, clip, tmp_path, kind):
    bad = corrupt(clip[0].read_text(), kind)
    path = tmp_path / f"{kind}.bvh"
    path.write_bytes(bad) if isinstance(bad, bytes) else path.write_text(bad)
    with pytest.raises(MotionFileError) as e:
        load_motion(path, body)
    assert str(path) in str(e.value) and "\n" not in str(e.value)


def test_missing_file(body, tmp_path):
    with pytest.raises(MotionFileError, match="no such file"):
        read_bvh(tmp_path / "nope.bvh", body)


def test_a_leading_bind_pose_is_dropped_with_a_note(body, tmp_path):
    """Frame 0 at the rest pose, then a smooth take posed far from it: frame 0 is dropped; the same
    take without the bind frame keeps every frame."""
    with torch.no_grad():
        rest = body.rest_joints(torch.zeros(1, 10))[0].double().numpy()
    offsets = np.zeros((22, 3))
    offsets[1:] = rest[1:] - rest[list(PARENTS[1:])]
    t = np.arange(20)[:, None, None] / 60.0
    take = 30.0 + 5.0 * np.sin(2 * np.pi * t + np.arange(22)[None, :, None]) * np.ones((1, 22, 3))
    root = np.tile(rest[0] * 100.0, (21, 1))
    with_bind = np.concatenate([np.zeros((1, 22, 3)), take])
    (tmp_path / "bind.bvh").write_text(bvh_text(offsets * 100.0, root, with_bind))
    (tmp_path / "take.bvh").write_text(bvh_text(offsets * 100.0, root[1:], take))
    dropped, kept = read_bvh(tmp_path / "bind.bvh", body), read_bvh(tmp_path / "take.bvh", body)
    assert dropped.num_frames == 20 and any(n.startswith("dropped frame 0: a bind pose") for n in dropped.notes)
    assert kept.num_frames == 20 and not any("dropped" in n for n in kept.notes)
    np.testing.assert_allclose(dropped.body_pose, kept.body_pose, atol=1e-6)
