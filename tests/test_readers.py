"""Motion readers: synthetic files of every supported format, and plausibility of the real clips."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from primal.data.coords import ZUP_TO_YUP
from primal.data.loading import iter_motion_files, load_many, load_motion
from primal.data.clip import Motion
from primal.data.readers import as_pelvis_fn, read_motion

T = 13  # frames of the synthetic clips
FPS = 120.0


def _params(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    g = np.random.default_rng(seed)
    return g.normal(0, 0.3, (T, 3)), g.normal(0, 0.5, (T, 3)), g.normal(0, 0.3, (T, 21, 3))


def write_smplx_npz(path, betas=None, split_keys=True, gender="neutral", **extra):
    """An AMASS SMPL-X N file: poses (T, 165) and the split keys, Z-up."""
    trans, root, pose = _params()
    poses = np.concatenate([root, pose.reshape(T, 63), np.zeros((T, 99))], 1)
    d = dict(poses=poses, trans=trans, betas=np.linspace(-1, 1, 16) if betas is None else betas,
             mocap_frame_rate=np.array(FPS), gender=np.array(gender), surface_model_type=np.array("smplx"))
    if split_keys:
        d.update(root_orient=root, pose_body=pose.reshape(T, 63), pose_hand=np.zeros((T, 90)))
    d.update(extra)
    np.savez(path, **d)
    return path


def write_smplh_npz(path, **extra):
    """An AMASS SMPL-H file: poses (T, 156), mocap_framerate, Z-up."""
    trans, root, pose = _params()
    poses = np.concatenate([root, pose.reshape(T, 63), np.zeros((T, 90))], 1)
    d = dict(poses=poses, trans=trans, betas=np.ones(16), mocap_framerate=np.array(FPS), gender=np.array("female"))
    d.update(extra)
    np.savez(path, **d)
    return path


def write_smpl(path, **extra):
    """A Meshcapade .smpl file (npz): smplVersion 2, Y-up."""
    trans, root, pose = _params()
    d = dict(smplVersion=np.int32(2), gender=np.int32(1), shapeParameters=np.zeros(10, np.float32),
             frameCount=np.int32(T), frameRate=np.float32(FPS), bodyTranslation=trans.astype(np.float32),
             bodyPose=np.concatenate([root[:, None], pose], 1).astype(np.float32))
    d.update(extra)
    with open(path, "wb") as f:  # np.savez would append .npz to the name
        np.savez(f, **d)
    return path


def fk(body, m: Motion) -> np.ndarray:
    with torch.no_grad():
        return body.joints(torch.from_numpy(m.betas), torch.from_numpy(m.transl), torch.from_numpy(m.root_orient),
                           torch.from_numpy(m.body_pose)).double().numpy()


# ---------------------------------------------------------------- synthetic files

def test_smplx_npz_is_converted_to_yup_pelvis_aware(tmp_path, body):
    path = write_smplx_npz(tmp_path / "a.npz")
    m = read_motion(path, body)
    assert (m.model_type, m.gender, m.fps, m.source_fps, m.source) == ("smplx", "neutral", FPS, FPS, str(path))
    assert m.transl.dtype == m.root_orient.dtype == m.body_pose.dtype == m.betas.dtype == np.float32
    assert m.body_pose.shape == (T, 21, 3) and m.betas.shape == (16,)
    # FK of the loaded (Y-up) motion = the point map applied to FK of the raw (Z-up) parameters
    trans, root, pose = _params()
    raw = Motion(trans.astype(np.float32), root.astype(np.float32), pose.astype(np.float32), m.betas, FPS)
    np.testing.assert_allclose(fk(body, m), fk(body, raw) @ ZUP_TO_YUP.T, atol=2e-5)
    np.testing.assert_allclose(m.body_pose, pose, atol=1e-6)  # body pose unchanged


def test_split_keys_only_and_poses_only_agree(tmp_path, body):
    a = read_motion(write_smplx_npz(tmp_path / "a.npz"), body)
    trans, root, pose = _params()
    np.savez(tmp_path / "b.npz", trans=trans, root_orient=root, pose_body=pose, betas=np.linspace(-1, 1, 16),
             mocap_frame_rate=FPS)  # no poses, no surface_model_type; (T, 21, 3) body pose
    b = read_motion(tmp_path / "b.npz", body)
    assert b.model_type == "smplx" and "gender missing; assumed neutral" in b.notes
    for k in ("transl", "root_orient", "body_pose"):
        np.testing.assert_allclose(getattr(a, k), getattr(b, k), atol=1e-6)


def test_smplh_uses_zero_betas_with_a_note(tmp_path, body):
    m = read_motion(write_smplh_npz(tmp_path / "h.npz"), body)
    assert m.model_type == "smplh" and m.gender == "female" and m.fps == FPS
    assert np.all(m.betas == 0) and m.betas.shape == (16,)
    assert any("SMPL-H betas replaced by zeros" in n for n in m.notes)
    # the conversion used P(0): FK with zero betas matches the point-mapped raw FK
    trans, root, pose = _params()
    raw = Motion(trans.astype(np.float32), root.astype(np.float32), pose.astype(np.float32), m.betas, FPS)
    np.testing.assert_allclose(fk(body, m), fk(body, raw) @ ZUP_TO_YUP.T, atol=2e-5)


def test_smpl_is_yup_already(tmp_path, body):
    path = write_smpl(tmp_path / "c.smpl", shapeParameters=np.arange(16, dtype=np.float32))
    m = read_motion(path, body)
    trans, root, pose = _params()
    assert (m.model_type, m.gender, m.fps) == ("smplx", "male", FPS)
    np.testing.assert_allclose(m.transl, trans, atol=1e-6)
    np.testing.assert_allclose(m.root_orient, root, atol=1e-6)
    np.testing.assert_allclose(m.body_pose, pose, atol=1e-6)
    assert m.betas.shape == (16,)


def test_format_comes_from_keys_not_extension(tmp_path, body):
    a = read_motion(write_smpl(tmp_path / "really_smpl.npz"), body)
    b = read_motion(write_smplx_npz(tmp_path / "really_amass.smpl.npz").rename(tmp_path / "x.smpl"), body)
    assert a.gender == "male" and b.model_type == "smplx" and "converted Z-up to Y-up" in b.notes


@pytest.mark.parametrize("gender,expect", [("male", "male"), (b"female", "female"), (" Female ", "female"),
                                           (np.int64(0), "neutral"), (np.int32(2), "female")])
def test_gender_spellings(tmp_path, body, gender, expect):
    assert read_motion(write_smplx_npz(tmp_path / "g.npz", gender=np.array(gender)), body).gender == expect


@pytest.mark.parametrize("k", [10, 16, 20, 300])
def test_all_betas_are_kept(tmp_path, body, k):
    betas = np.linspace(-0.5, 0.5, k)
    m = read_motion(write_smplx_npz(tmp_path / "b.npz", betas=betas), body)
    np.testing.assert_allclose(m.betas, betas, atol=1e-6)


def test_pelvis_callable_equals_body_model(tmp_path, body):
    path = write_smplx_npz(tmp_path / "a.npz")
    fn = as_pelvis_fn(body)
    a, b = read_motion(path, body), read_motion(path, lambda betas: fn(betas))
    np.testing.assert_array_equal(a.transl, b.transl)


def test_framerate_spellings_and_odd_rates(tmp_path, body):
    write_smplh_npz(tmp_path / "h.npz", mocap_framerate=np.array(59.94))
    m = load_motion(tmp_path / "h.npz", body)
    assert m.source_fps == pytest.approx(59.94) and m.fps == 30.0
    assert m.num_frames == int((T - 1) * 30 / 59.94) + 1


def test_iter_and_load_many_skip(tmp_path, body):
    (tmp_path / "sub" / "deep").mkdir(parents=True)
    good = [write_smplx_npz(tmp_path / "sub" / "b.npz"), write_smpl(tmp_path / "sub" / "deep" / "a.smpl")]
    (tmp_path / "sub" / "notes.txt").write_text("not motion")
    bad = tmp_path / "a_bad.npz"
    bad.write_bytes(b"")
    files = list(iter_motion_files(tmp_path))
    assert files == sorted([bad, *good])
    motions, rejected = load_many(files, body, on_error="skip")
    assert len(motions) == 2 and rejected == [(str(bad), "empty file (0 bytes)")]
    with pytest.raises(ValueError, match="a_bad.npz"):
        load_many(files, body, on_error="raise")


# ---------------------------------------------------------------- real clips

def _real(mocap_dir, body) -> dict[str, tuple[Motion, np.ndarray]]:
    files = [p for p in iter_motion_files(mocap_dir) if p.parent.name in ("smplx", "amass-smplh")]
    if not files:
        pytest.skip(f"no SMPL-X/SMPL-H clips under {mocap_dir}")
    out = {}
    for p in files:
        m = load_motion(p, body)
        out[p.name] = (m, fk(body, m))
    return out


@pytest.fixture(scope="module")
def real(mocap_dir, body):
    return _real(mocap_dir, body)


def _knee_angle(j: np.ndarray, hip: int, knee: int, ankle: int) -> np.ndarray:
    u, v = j[:, hip] - j[:, knee], j[:, ankle] - j[:, knee]
    return np.degrees(np.arccos((u * v).sum(-1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)))


def test_real_clips_load_yup_at_30fps(real):
    assert {"jumping-jacks.smpl", "smplcodec_avatar.smpl", "human_body_prior_amass_sample.npz"} <= set(real)
    for name, (m, j) in real.items():
        assert m.fps == 30.0 and m.source_fps == pytest.approx(120.0, abs=1e-3), name
        assert m.num_frames == int(round(m.duration * 30)) + 1
        assert np.median(j[:, 15, 1] - j[:, 0, 1]) > 0.3, f"{name}: head not above pelvis (not Y-up)"


def test_real_clips_floor_and_pelvis_height(real):
    seated = set()
    for name, (m, j) in real.items():
        low = j[..., 1].min(1)                          # (T,) lowest joint per frame
        floor = np.percentile(low, 5)
        assert abs(floor) < 0.15, f"{name}: floor at {floor:.3f} m"
        assert floor - low.min() < 0.03, f"{name}: joints well below the floor"
        assert np.median(low) - floor < 0.05, f"{name}: lowest joint not on a consistent floor"
        straight = (_knee_angle(j, 1, 4, 7) > 155) & (_knee_angle(j, 2, 5, 8) > 155)
        if straight.mean() < 0.1:
            seated.add(name)
            assert 0.5 < np.median(j[:, 0, 1]) - floor < 0.8, name
            continue
        pelvis = np.median(j[straight, 0, 1]) - floor
        assert 0.8 < pelvis < 1.2, f"{name}: standing pelvis height {pelvis:.3f} m"
    # the one take with bent legs throughout (thighs ~67 deg from vertical): seated, in both fits
    assert seated == {"nghorbani-amass_amass_sample.npz", "smplcodec_avatar.smpl"}


def test_real_twin_fits_agree_after_conversion(real):
    """The SMPL-H npz (Z-up, converted) and the SMPL-X .smpl (Y-up) fits of one take: same posture."""
    jh, jx = real["nghorbani-amass_amass_sample.npz"][1], real["smplcodec_avatar.smpl"][1]
    rh, rx = jh - jh[:, :1], jx - jx[:, :1]             # root-relative (T, 22, 3)
    errs = []
    for a in np.radians(np.arange(0, 360, 2)):          # the two worlds differ by a yaw only
        c, s = np.cos(a), np.sin(a)
        ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        errs.append(np.linalg.norm(rh @ ry.T - rx, axis=-1).mean())
    assert min(errs) < 0.06, f"twin fits differ by {min(errs):.3f} m after the best yaw"


def test_real_walk_speed_and_direction(real):
    m, j = real["human_body_prior_amass_sample.npz"]
    v = np.diff(j[:, 0], axis=0) * m.fps
    v[:, 1] = 0                                         # (T-1, 3) horizontal pelvis velocity
    assert 0.4 < np.linalg.norm(v, axis=1).mean() < 0.9
    x = j[:-1, 1] - j[:-1, 2]
    x[:, 1] = 0
    fwd = np.cross(x / np.linalg.norm(x, axis=1, keepdims=True), [0.0, 1.0, 0.0])  # (T-1, 3) facing
    along = (fwd * v).sum(1)
    assert along[: len(along) // 2].mean() > 0.3, "does not walk forwards (mirrored conversion?)"
    assert along[-30:].mean() < 0, "the last second should be walking backwards"
