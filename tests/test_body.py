"""Body models and FK: rest joints, batching, gradients, and agreement with mannequin-x and smplx."""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from primal.body import forward_kinematics, make_body
from primal.body.models import MannequinBody, SmplxBody
from primal.body.rotations import aa_to_mat
from primal.body.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS, joint_index

D = torch.float64


def random_pose(gen, *lead, scale=0.6, dtype=torch.float32):
    """(root_orient (..., 3) any orientation, body_pose (..., 21, 3) moderate, transl (..., 3))."""
    axis = torch.randn(*lead, 3, generator=gen, dtype=D)
    root = axis / axis.norm(dim=-1, keepdim=True) * torch.rand(*lead, 1, generator=gen, dtype=D) * 3.0
    body = torch.randn(*lead, 21, 3, generator=gen, dtype=D) * scale
    transl = torch.randn(*lead, 3, generator=gen, dtype=D)
    return root.to(dtype), body.to(dtype), transl.to(dtype)


# --- skeleton -------------------------------------------------------------------------------------
def test_skeleton_tables():
    assert len(JOINT_NAMES) == len(PARENTS) == NUM_JOINTS == 22
    assert all(p < j for j, p in enumerate(PARENTS))  # topological order
    assert joint_index("left_foot") == 10 and joint_index("right_foot") == 11
    with pytest.raises(KeyError, match="known"):
        joint_index("tail")


# --- FK -------------------------------------------------------------------------------------------
def test_zero_pose_gives_rest_joints(body, gen):
    betas = torch.randn(6, 10, generator=gen)
    rest = body.rest_joints(betas)
    assert rest.shape == (6, 22, 3)
    zero = torch.zeros(6, 3)
    torch.testing.assert_close(body.joints(betas, zero, zero, torch.zeros(6, 63)), rest, atol=1e-6, rtol=0)
    t = torch.randn(6, 3, generator=gen)
    torch.testing.assert_close(body.joints(betas, t, zero, torch.zeros(6, 21, 3)), rest + t[:, None], atol=1e-6, rtol=0)
    # shape matters and is linear in the betas
    assert (rest[0] - rest[1]).abs().max() > 1e-3
    r0 = body.rest_joints(torch.zeros(10))
    torch.testing.assert_close(body.rest_joints(2 * betas) - r0, 2 * (rest - r0), atol=1e-5, rtol=0)


def test_rest_skeleton_is_plausible(body):
    rest = body.rest_joints(torch.zeros(10))
    assert rest[joint_index("head"), 1] > rest[0, 1] > rest[joint_index("left_ankle"), 1]  # y up
    assert rest[joint_index("left_hip"), 0] > 0 > rest[joint_index("right_hip"), 0]  # left is +x
    assert rest[joint_index("left_foot"), 2] > rest[joint_index("left_ankle"), 2]  # faces +z


def test_pelvis_rest(body, gen):
    betas = torch.randn(4, 10, generator=gen)
    p = body.pelvis_rest(betas)
    assert p.shape == (4, 3)
    torch.testing.assert_close(p, body.rest_joints(betas)[:, 0])
    # the root rotates about the pelvis: with zero translation the pelvis stays at P(beta)
    root, pose, _ = random_pose(gen, 4)
    j = body.joints(betas, torch.zeros(4, 3), root, pose)
    torch.testing.assert_close(j[:, 0], p, atol=1e-6, rtol=0)


def test_fk_batched_over_arbitrary_leading_shape(body, gen):
    lead = (2, 3, 5)
    betas = torch.randn(*lead, 10, generator=gen)
    root, pose, transl = random_pose(gen, *lead)
    out = body.joints(betas, transl, root, pose)
    assert out.shape == (*lead, 22, 3)
    flat = [body.joints(b[None], t[None], r[None], p[None])[0]
            for b, t, r, p in zip(betas.reshape(-1, 10), transl.reshape(-1, 3), root.reshape(-1, 3),
                                  pose.reshape(-1, 21, 3))]
    torch.testing.assert_close(out.reshape(-1, 22, 3), torch.stack(flat), atol=1e-6, rtol=0)
    # one shape broadcast over all poses
    out1 = body.joints(betas[0, 0, 0], transl, root, pose)
    ref1 = body.joints(betas[0, 0, 0].expand(*lead, 10), transl, root, pose)
    torch.testing.assert_close(out1, ref1, atol=1e-6, rtol=0)


def test_fk_gradcheck(gen):
    rest = (torch.randn(1, 22, 3, generator=gen, dtype=D) * 0.3).requires_grad_(True)
    aa = (torch.randn(1, 22, 3, generator=gen, dtype=D) * 0.5).requires_grad_(True)
    transl = torch.randn(1, 3, generator=gen, dtype=D).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda r, a, t: forward_kinematics(r, aa_to_mat(a), t), (rest, aa, transl))


def test_body_joints_differentiable_in_betas(body64, gen):
    betas = torch.randn(1, 10, generator=gen, dtype=D).requires_grad_(True)
    root, pose, transl = random_pose(gen, 1, dtype=D)
    assert torch.autograd.gradcheck(lambda b: body64.joints(b, transl, root, pose), (betas,))


def test_extra_betas_are_ignored_with_a_warning(gen):
    body = MannequinBody()
    b16 = torch.randn(3, 16, generator=gen)
    with pytest.warns(UserWarning, match="10 betas"):
        r16 = body.rest_joints(b16)
    torch.testing.assert_close(r16, body.rest_joints(b16[:, :10]))
    torch.testing.assert_close(body.rest_joints(b16[:, :4]), body.rest_joints(
        torch.cat([b16[:, :4], torch.zeros(3, 6)], -1)))


# --- against mannequin-x's own skeleton ----------------------------------------------------------
def _our_name(mannequin_name: str) -> str:
    """mannequin-x (body-models) SMPL-X names -> ours: 'L_Hip' -> 'left_hip', 'Spine1' -> 'spine1'."""
    if mannequin_name.startswith("L_"):
        return "left_" + mannequin_name[2:].lower()
    if mannequin_name.startswith("R_"):
        return "right_" + mannequin_name[2:].lower()
    return mannequin_name.lower()


@pytest.mark.parametrize("dtype,atol", [(torch.float32, 1e-4), (torch.float64, 2e-5)])
def test_mannequin_body_matches_mannequin_x(dtype, atol, gen):
    mannequin = pytest.importorskip("mannequin")
    body = MannequinBody().to(dtype)
    b = 8
    for _ in range(3):
        betas = torch.randn(10, generator=gen, dtype=D) * 1.5
        m = mannequin.Mannequin(kind="convex", shape=betas.numpy().astype(np.float32))
        names = [_our_name(n) for n in m.joint_names]
        take = [names.index(n) for n in JOINT_NAMES]  # mannequin-x index of each of our joints
        assert [m.parents[i] for i in take] == [-1] + [take[p] for p in PARENTS[1:]]
        root, pose, transl = random_pose(gen, b, dtype=D)
        # SMPL-X global_orient == mannequin's pelvis_rotation (about the pelvis); its global_rotation
        # rotates about the world origin instead. Zero hand pose gets mannequin's relaxed hand mean:
        # it moves fingers only, never the 22 body joints.
        tf = m.forward_skeleton(pose.numpy(), np.zeros((b, 3, 3)), np.zeros((b, 30, 3)),
                                pelvis_rotation=root.numpy(), global_translation=transl.numpy())
        ref = torch.from_numpy(np.ascontiguousarray(tf[:, take, :3, :][..., 3]))
        ours = body.joints(betas.to(dtype), transl.to(dtype), root.to(dtype), pose.to(dtype))
        torch.testing.assert_close(ours.double(), ref, atol=atol, rtol=0)
        # mannequin's global_rotation G acts about the world origin, before global_translation t:
        # ours with root <- G root and transl <- G (0 + P) - P + t (the pelvis-aware formula of
        # canonical/coords applied to a zero translation)
        g = aa_to_mat(torch.randn(b, 3, generator=gen, dtype=D))
        tf = m.forward_skeleton(pose.numpy(), np.zeros((b, 3, 3)), np.zeros((b, 30, 3)),
                                pelvis_rotation=root.numpy(), global_rotation=_mat_to_aa_np(g),
                                global_translation=transl.numpy())
        ref = torch.from_numpy(np.ascontiguousarray(tf[:, take, :3, :][..., 3]))
        p = body.pelvis_rest(betas.to(dtype)).double()
        root_g = (g @ aa_to_mat(root)).to(dtype)
        transl_g = ((g @ p[..., None])[..., 0] - p + transl).to(dtype)
        ours = body.joints_from_rotmats(betas.to(dtype), transl_g,
                                        torch.cat([root_g[:, None], aa_to_mat(pose).to(dtype)], 1))
        torch.testing.assert_close(ours.double(), ref, atol=atol, rtol=0)


def _mat_to_aa_np(r: torch.Tensor) -> np.ndarray:
    from primal.body.rotations import mat_to_aa
    return mat_to_aa(r).numpy()


# --- against the smplx package -------------------------------------------------------------------
def _smplx_parents() -> np.ndarray:
    """The 55 SMPL-X parents: body 0-21, jaw/eyes 22-24 (head), 5 fingers x 3 per hand (25-39, 40-54)."""
    par = list(PARENTS) + [15, 15, 15]
    for wrist in (20, 21):
        for _ in range(5):
            base = len(par)
            par += [wrist, base, base + 1]
    assert len(par) == 55
    return np.asarray(par, np.int64)


def _fake_smplx_arrays(num_shape: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Every array smplx 0.1.28 reads from an SMPL-X .npz, with the real shapes and random values.

    The vertex count stays the real 10475: smplx picks extra joints at hard-coded vertex ids (up to
    9929). Vertices are grouped around plausible joints so the regressed skeleton looks like a body.
    """
    rng = np.random.default_rng(seed)
    nv, nf, nj = 10475, 20908, 55
    centres = rng.normal(0.0, 0.1, (nj, 3))
    centres[:22] = MannequinBody().joint_rest.numpy()
    owner = np.arange(nv) % nj
    v_template = (centres[owner] + rng.normal(0.0, 0.02, (nv, 3))).astype(np.float32)
    j_reg = np.zeros((nj, nv), np.float32)
    j_reg[owner, np.arange(nv)] = rng.uniform(0.1, 1.0, nv)
    j_reg /= j_reg.sum(1, keepdims=True)
    shape_dirs = rng.normal(0.0, 0.01, (nj, 3, num_shape))[owner] + rng.normal(0.0, 0.002, (nv, 3, num_shape))
    kintree = np.stack([_smplx_parents(), np.arange(nj)])
    kintree[0, 0] = 2**32 - 1  # as in the shipped files (smplx resets it to -1)
    return {
        "v_template": v_template,
        "f": rng.integers(0, nv, (nf, 3)).astype(np.uint32),
        "shapedirs": shape_dirs.astype(np.float32),
        "posedirs": np.zeros((nv, 3, (nj - 1) * 9), np.float32),  # pose correctives never move joints
        "J_regressor": j_reg,
        "kintree_table": kintree,
        "weights": np.eye(nj, dtype=np.float32)[owner],
        "hands_componentsl": rng.normal(0, 0.1, (45, 45)).astype(np.float32),
        "hands_componentsr": rng.normal(0, 0.1, (45, 45)).astype(np.float32),
        "hands_meanl": rng.normal(0, 0.3, 45).astype(np.float32),
        "hands_meanr": rng.normal(0, 0.3, 45).astype(np.float32),
        "lmk_faces_idx": rng.integers(0, nf, 51).astype(np.int64),
        "lmk_bary_coords": np.full((51, 3), 1 / 3, np.float32),
        "dynamic_lmk_faces_idx": rng.integers(0, nf, (79, 17)).astype(np.int64),
        "dynamic_lmk_bary_coords": np.full((79, 17, 3), 1 / 3, np.float32),
        "joint2num": np.array({"pelvis": 0}, dtype=object),  # the shipped files carry pickled dicts
    }


@pytest.fixture(scope="module")
def smplx_files(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("smplx_model")
    out = {}
    for name, k in (("v11", 400), ("v10", 20)):  # 300 shape + 100 expression; the old 10 + 10
        out[name] = d / f"SMPLX_NEUTRAL_{name}.npz"
        np.savez(out[name], **_fake_smplx_arrays(k))
    yield out
    for p in out.values():
        p.unlink()


def _smplx_joints(path: Path, num_betas: int, betas, root, pose, transl) -> torch.Tensor:
    smplx = pytest.importorskip("smplx")
    b = betas.shape[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = smplx.SMPLX(model_path=str(path), num_betas=num_betas, use_pca=False, batch_size=b)
    assert model.num_betas == min(num_betas, 10 if "v10" in path.name else 300)
    with torch.no_grad():
        out = model(betas=betas[:, : model.num_betas], global_orient=root, body_pose=pose.reshape(b, 63),
                    transl=transl, return_verts=False)
    return out.joints[:, :22]


def test_smplx_body_matches_smplx(smplx_files, gen):
    b = 6
    betas = torch.randn(b, 16, generator=gen) * 1.5
    root, pose, transl = random_pose(gen, b)
    ref = _smplx_joints(smplx_files["v11"], 16, betas, root, pose, transl)
    body = SmplxBody(smplx_files["v11"], num_betas=16)
    assert body.num_betas == 16
    torch.testing.assert_close(body.joints(betas, transl, root, pose), ref, atol=1e-4, rtol=0)
    # the 16 betas all count (no silent truncation to 10)
    b10 = betas.clone()
    b10[:, 10:] = 0
    assert (body.rest_joints(betas) - body.rest_joints(b10)).abs().max() > 1e-3
    # make_body is the config entry point
    torch.testing.assert_close(make_body("smplx", str(smplx_files["v11"]), 16).joints(betas, transl, root, pose),
                               ref, atol=1e-4, rtol=0)


def test_smplx_body_old_20_component_file_uses_10_betas(smplx_files, gen):
    # SMPL-X v1.0 files hold 10 shape + 10 expression directions: betas 10..15 must not become
    # expression offsets (smplx itself caps num_betas at 10 for such files)
    b = 4
    betas = torch.randn(b, 16, generator=gen)
    root, pose, transl = random_pose(gen, b)
    ref = _smplx_joints(smplx_files["v10"], 16, betas, root, pose, transl)
    with pytest.warns(UserWarning, match="10 shape components"):
        body = SmplxBody(smplx_files["v10"], num_betas=16)
    assert body.num_betas == 10
    with pytest.warns(UserWarning):
        ours = body.joints(betas, transl, root, pose)
    torch.testing.assert_close(ours, ref, atol=1e-4, rtol=0)


def test_bad_smplx_model_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        SmplxBody(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="model_path"):
        make_body("smplx")
    with pytest.raises(ValueError, match="unknown body model"):
        make_body("smpl-xx")
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"PK\x03\x04 definitely not a zip archive")
    with pytest.raises(ValueError, match="cannot read"):
        SmplxBody(garbage)
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match="cannot read"):
        SmplxBody(empty)
    single = tmp_path / "single.npy"
    np.save(single, np.zeros((10, 3)))
    with pytest.raises(ValueError, match="npz"):
        SmplxBody(single)
    nv = 30
    good = {"v_template": np.zeros((nv, 3)), "shapedirs": np.zeros((nv, 3, 400)), "J_regressor": np.zeros((55, nv))}
    for key, bad, match in (("J_regressor", None, "missing key 'J_regressor'"),
                            ("J_regressor", np.zeros((55, nv + 1)), "J_regressor has shape"),
                            ("J_regressor", np.zeros((10, nv)), "J_regressor has shape"),
                            ("shapedirs", np.zeros((nv, 400)), "shapedirs has shape"),
                            ("v_template", np.zeros((nv, 2)), "v_template has shape"),
                            ("v_template", np.array(["a"] * nv), "dtype")):
        arrays = dict(good)
        if bad is None:
            del arrays[key]
        else:
            arrays[key] = bad
        path = tmp_path / f"bad_{key}.npz"
        np.savez(path, **arrays)
        with pytest.raises(ValueError, match=match):
            SmplxBody(path)
    np.savez(tmp_path / "ok.npz", **good)
    assert SmplxBody(tmp_path / "ok.npz").num_betas == 16
