"""Bad motion files: every corruption gives a one-line MotionFileError naming the file, never a traceback."""
from __future__ import annotations

import zipfile

import numpy as np
import pytest

from primal.data.errors import MotionFileError
from primal.data.loading import load_motion

T = 12


def valid_amass() -> dict[str, np.ndarray]:
    """Members of a small valid AMASS SMPL-X N file (Z-up, 120 fps)."""
    g = np.random.default_rng(1)
    return dict(poses=g.normal(0, 0.3, (T, 165)), trans=g.normal(0, 0.3, (T, 3)), betas=np.zeros(16),
                mocap_frame_rate=np.array(120.0), gender=np.array("male"), surface_model_type=np.array("smplx"))


def valid_smpl() -> dict[str, np.ndarray]:
    g = np.random.default_rng(2)
    return dict(smplVersion=np.int32(2), gender=np.int32(0), shapeParameters=np.zeros(10, np.float32),
                frameCount=np.int32(T), frameRate=np.float32(120),
                bodyTranslation=g.normal(0, 1, (T, 3)).astype(np.float32),
                bodyPose=g.normal(0, 0.3, (T, 22, 3)).astype(np.float32))


def save(path, members: dict, compressed: bool = False):
    with open(path, "wb") as f:
        (np.savez_compressed if compressed else np.savez)(f, **members)
    return path


def changed(base: dict, **kw) -> dict:
    d = {**base, **kw}
    return {k: v for k, v in d.items() if v is not None}  # None removes a key


def with_nan(a: np.ndarray, value: float) -> np.ndarray:
    a = a.copy()
    a.flat[5] = value
    return a


A, S = valid_amass(), valid_smpl()
CASES = {  # name -> (members, expected reason fragment)
    "missing_trans": (changed(A, trans=None), "missing key 'trans'"),
    "missing_poses": (changed(A, poses=None), "missing key 'poses'"),
    "missing_fps": (changed(A, mocap_frame_rate=None), "missing frame rate"),
    "missing_betas": (changed(A, betas=None), "missing key 'betas'"),
    "trans_shape": (changed(A, trans=np.zeros((T, 2))), "'trans' has shape"),
    "poses_width": (changed(A, poses=np.zeros((T, 100))), "'poses' has shape"),
    "poses_width_no_model": (changed(A, poses=np.zeros((T, 72)), surface_model_type=None),
                             "cannot tell the body model"),
    "betas_2d": (changed(A, betas=np.zeros((3, 4))), "'betas' has shape"),
    "frames_disagree": (changed(A, trans=np.zeros((T - 1, 3))), "frame counts disagree"),
    "poses_str": (changed(A, poses=np.full((T, 165), "x")), "'poses' has dtype"),
    "trans_int": (changed(A, trans=np.zeros((T, 3), np.int64)), "'trans' has dtype"),
    "fps_str": (changed(A, mocap_frame_rate=np.array("120")), "must be a number"),
    "fps_array": (changed(A, mocap_frame_rate=np.array([120.0, 60.0])), "must be a number"),
    "nan_poses": (changed(A, poses=with_nan(A["poses"], np.nan)), "NaN/inf"),
    "inf_trans": (changed(A, trans=with_nan(A["trans"], np.inf)), "NaN/inf"),
    "nan_betas": (changed(A, betas=with_nan(A["betas"], np.nan)), "NaN/inf"),
    "nan_fps": (changed(A, mocap_frame_rate=np.array(np.nan)), "frame rate"),
    "fps_0": (changed(A, mocap_frame_rate=np.array(0.0)), "implausible frame rate"),
    "fps_neg": (changed(A, mocap_frame_rate=np.array(-30.0)), "implausible frame rate"),
    "fps_huge": (changed(A, mocap_frame_rate=np.array(1e6)), "implausible frame rate"),
    "one_frame": (changed(A, poses=A["poses"][:1], trans=A["trans"][:1]), "only 1 frame"),
    "zero_frames": (changed(A, poses=A["poses"][:0], trans=A["trans"][:0]), "no frames"),
    "mano": (changed(A, surface_model_type=np.array("mano")), "unsupported body model 'mano'"),
    "smpl_model": (changed(A, surface_model_type=np.array(b"smpl")), "unsupported body model 'smpl'"),
    "gender_unknown": (changed(A, gender=np.array("alien")), "unknown gender"),
    "gender_enum": (changed(A, gender=np.array(7)), "unknown gender enum"),
    "no_known_keys": ({"foo": np.zeros(3)}, "unrecognised motion file"),
    "smpl_version": (changed(S, smplVersion=np.int32(1)), "unsupported smplVersion 1"),
    "smpl_pose_shape": (changed(S, bodyPose=np.zeros((T, 24, 3), np.float32)), "'bodyPose' has shape"),
    "smpl_frame_count": (changed(S, frameCount=np.int32(T + 5)), "frameCount"),
    "smpl_nan": (changed(S, bodyTranslation=with_nan(S["bodyTranslation"], np.nan)), "NaN/inf"),
    "smpl_fps_0": (changed(S, frameRate=np.float32(0)), "implausible frame rate"),
    "smpl_no_shape": (changed(S, shapeParameters=None), "missing key 'shapeParameters'"),
}


def check(path, body, fragment: str, **kw) -> None:
    with pytest.raises(MotionFileError) as info:
        load_motion(path, body, **kw)
    msg = str(info.value)
    assert msg.startswith(str(path) + ": ") and "\n" not in msg and path.name in msg
    assert fragment in msg, msg


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_members(tmp_path, body, name):
    members, fragment = CASES[name]
    check(save(tmp_path / f"{name}.npz", members), body, fragment)


def test_valid_files_load(tmp_path, body):
    assert load_motion(save(tmp_path / "ok.npz", A), body).num_frames == 3   # 11 / 120 s -> 0, 1/30, 2/30
    assert load_motion(save(tmp_path / "ok.smpl", S), body).gender == "neutral"


def test_missing_and_directory(tmp_path, body):
    check(tmp_path / "nope.npz", body, "no such file")
    (tmp_path / "dir.npz").mkdir()
    check(tmp_path / "dir.npz", body, "not a regular file")


def test_zero_bytes_truncated_garbage(tmp_path, body):
    good = save(tmp_path / "good.npz", A).read_bytes()
    (tmp_path / "zero.npz").write_bytes(b"")
    check(tmp_path / "zero.npz", body, "empty file")
    for cut in (10, len(good) // 2, len(good) - 10):
        (tmp_path / f"trunc{cut}.npz").write_bytes(good[:cut])
        check(tmp_path / f"trunc{cut}.npz", body, "not an npz archive")
    (tmp_path / "garbage.smpl").write_bytes(np.random.default_rng(0).bytes(4096))
    check(tmp_path / "garbage.smpl", body, "not an npz archive")
    np.save(tmp_path / "plain.npy", np.zeros(3))  # an .npy, not an archive
    check((tmp_path / "plain.npy").rename(tmp_path / "plain.npz"), body, "not an npz archive")


@pytest.mark.parametrize("content", [b"", b"this is not an npy member" * 10])
def test_garbage_member_is_not_an_array(tmp_path, body, content):
    path = save(tmp_path / "member.npz", changed(A, betas=None))
    with zipfile.ZipFile(path, "a") as z:  # numpy hands such a member back as raw bytes
        z.writestr("betas.npy", content)
    check(path, body, "member 'betas' is not a numpy array")


def test_pickled_member_is_refused(tmp_path, body):
    path = save(tmp_path / "pickled.npz", changed(A, gender=np.array([{"g": "male"}], dtype=object)))
    check(path, body, "member 'gender' is unreadable")


def test_too_short_for_min_frames(tmp_path, body):
    check(save(tmp_path / "short.npz", A), body, "too short: 3 frames at 30 fps (minimum 16)", min_frames=16)


@pytest.mark.parametrize("compressed", [False, True])
def test_random_byte_flips_never_escape(tmp_path, body, compressed):
    good = save(tmp_path / "good.npz", A, compressed).read_bytes()
    g = np.random.default_rng(3)
    for i in range(40):
        data = bytearray(good)
        for pos in g.integers(0, len(data), size=int(g.integers(1, 6))):
            data[pos] = int(g.integers(0, 256))
        path = tmp_path / f"flip{i}.npz"
        path.write_bytes(bytes(data))
        try:
            load_motion(path, body)
        except MotionFileError as e:
            assert str(e).startswith(f"{path}: ") and "\n" not in str(e)
