"""Export: BVH and .smpl read back to the same joints; the glb reloads and skins to the same mesh."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from fakes import smooth_motion
from primal.data.bvh import parse_bvh, skeleton_map
from primal.data.readers import Motion, read_motion
from primal.io.bvh_export import euler_zyx_degrees, write_bvh
from primal.io.smpl_export import write_smpl

MM = 1e-3


def motion(frames: int = 24, seed: int = 3, zero_betas: bool = False, source: str = "walk.npz") -> Motion:
    transl, pose, betas = smooth_motion(frames, seed)
    if zero_betas:
        betas = np.zeros_like(betas)
    return Motion(transl, pose[:, 0], pose[:, 1:], betas, fps=30.0, gender="female", source=source)


def joints(body, m: Motion) -> np.ndarray:
    with torch.no_grad():
        return body.joints(torch.from_numpy(np.asarray(m.betas[:10], np.float32)), torch.from_numpy(m.transl),
                           torch.from_numpy(m.root_orient), torch.from_numpy(m.body_pose)).double().numpy()


def test_euler_zyx_inverts_rz_ry_rx_including_gimbal_lock():
    from primal.data.bvh import _axis_rotation

    rng = np.random.default_rng(0)
    angles = rng.uniform(-170, 170, (50, 3))
    angles[:5, 1] = [90, -90, 89.9999, -90, 90]
    z, y, x = (np.radians(angles[:, i]) for i in range(3))
    rot = _axis_rotation(2, z) @ _axis_rotation(1, y) @ _axis_rotation(0, x)
    e = np.radians(euler_zyx_degrees(rot))
    back = _axis_rotation(2, e[:, 0]) @ _axis_rotation(1, e[:, 1]) @ _axis_rotation(0, e[:, 2])
    np.testing.assert_allclose(back, rot, atol=1e-7)


def test_bvh_round_trip_gives_the_same_joints(body, tmp_path):
    m = motion(zero_betas=True)
    path = write_bvh(tmp_path / "walk.bvh", m, body)
    back = read_motion(path, body)
    assert back.num_frames == m.num_frames and abs(back.fps - 30.0) < 1e-6
    assert np.abs(joints(body, back) - joints(body, m)).max() < MM


def test_an_independent_bvh_reader_gets_the_same_joints(body, tmp_path):
    """bvhio (PyPI; its own parser and forward kinematics) reads the export: every joint of every frame
    within 1 mm of the body model's, for a shaped body."""
    bvhio = pytest.importorskip("bvhio", reason="bvhio (the dev extra) is not installed")
    from primal.io.bvh_export import JOINT_NAMES

    m = motion()
    root = bvhio.readAsHierarchy(str(write_bvh(tmp_path / "walk.bvh", m, body)))
    layout = [j for j, _, _ in root.layout()]
    order = [[j.Name for j in layout].index(name) for name in JOINT_NAMES]
    pos = np.zeros((m.num_frames, len(layout), 3))
    for f in range(m.num_frames):
        root.loadPose(f)
        pos[f] = [[j.PositionWorld.x, j.PositionWorld.y, j.PositionWorld.z] for j in layout]
    assert len(layout) == 22 and np.abs(pos[:, order] - joints(body, m)).max() < MM


def test_bvh_holds_the_shaped_skeleton_exactly(body, tmp_path):
    """With non-zero betas the file's own joint positions are the shaped body's (the reader, which
    has no shape, retargets them onto the neutral body)."""
    m = motion()
    clip = parse_bvh(write_bvh(tmp_path / "shaped.bvh", m, body))
    kind, idx = skeleton_map(clip, "shaped.bvh")
    assert kind == "mixamo" and len(clip.names) == 22
    _, pos = clip.global_transforms()
    assert np.abs(pos[:, idx] - joints(body, m)).max() < MM


def test_smpl_round_trip_keeps_joints_shape_gender_and_rate(body, tmp_path):
    m = motion()
    back = read_motion(write_smpl(tmp_path / "walk.smpl", m), body)
    assert (back.gender, back.fps, back.num_frames) == ("female", 30.0, m.num_frames)
    np.testing.assert_allclose(back.betas, m.betas)
    assert np.abs(joints(body, back) - joints(body, m)).max() < MM


def test_real_clip_exports_round_trip(body, mocap_dir, tmp_path):
    src = mocap_dir / "smplx" / "jumping-jacks.smpl"
    if not src.is_file():
        pytest.skip(f"{src} not found")
    m = read_motion(src, body)
    m = m.replace(transl=m.transl[:60], root_orient=m.root_orient[:60], body_pose=m.body_pose[:60])
    back = read_motion(write_smpl(tmp_path / "jj.smpl", m), body)
    assert np.abs(joints(body, back) - joints(body, m)).max() < MM
    clip = parse_bvh(write_bvh(tmp_path / "jj.bvh", m, body))
    _, pos = clip.global_transforms()
    assert np.abs(pos[:, skeleton_map(clip, "jj.bvh")[1]] - joints(body, m)).max() < MM


def _accessor(doc, index: int, dtype, width: int) -> np.ndarray:
    blob = doc.binary_blob()
    acc = doc.accessors[index]
    view = doc.bufferViews[acc.bufferView]
    return np.frombuffer(blob[view.byteOffset:view.byteOffset + view.byteLength], dtype).reshape(acc.count, width)


@pytest.mark.parametrize("mesh", ["wooden", "convex"])
def test_glb_reloads_and_skins_to_the_mannequin(tmp_path, mesh):
    import pygltflib
    from scipy.spatial.transform import Rotation

    from primal.io.gltf_export import write_glb
    from primal.render.bodymesh import MannequinMesh

    m = motion(frames=12)
    doc = pygltflib.GLTF2().load(str(write_glb(tmp_path / "walk.glb", m, mesh)))
    skin = doc.skins[0]
    nj = len(skin.joints)
    mannequin = MannequinMesh(m.betas, mesh)
    assert nj == len(mannequin.model.parents) and len(doc.nodes) == nj + 1 and len(doc.meshes) == 1
    assert len(doc.animations) == 1 and len(doc.animations[0].channels) == nj + 1  # rotations + root translation
    prim = doc.meshes[0].primitives[0]
    assert doc.accessors[prim.attributes.POSITION].count == mannequin.model.num_vertices
    assert doc.accessors[prim.indices].count == 3 * len(mannequin.faces)
    samplers = doc.animations[0].samplers
    assert all(doc.accessors[s.input].count == 12 and doc.accessors[s.output].count == 12 for s in samplers)
    assert doc.accessors[samplers[0].input].max == pytest.approx([11 / 30])

    # glTF skinning at one frame: v = sum_k w_k (J_k IBM_k) v_bind, with J from the animation
    t = 7
    parent = {c: j for j, node in enumerate(doc.nodes[:nj]) for c in node.children}
    world = []
    for j in range(nj):
        local = np.eye(4)
        local[:3, :3] = Rotation.from_quat(_accessor(doc, samplers[j].output, np.float32, 4)[t]).as_matrix()
        local[:3, 3] = _accessor(doc, samplers[nj].output, np.float32, 3)[t] if j == 0 else doc.nodes[j].translation
        world.append(local if j == 0 else world[parent[j]] @ local)
    ibm = _accessor(doc, skin.inverseBindMatrices, np.float32, 16).reshape(nj, 4, 4).transpose(0, 2, 1)
    skinning = np.stack(world) @ ibm
    pos = _accessor(doc, prim.attributes.POSITION, np.float32, 3)
    jo = _accessor(doc, prim.attributes.JOINTS_0, np.uint16, 4)
    we = _accessor(doc, prim.attributes.WEIGHTS_0, np.float32, 4)
    v = np.einsum("vk,vkab,vb->va", we, skinning[jo], np.c_[pos, np.ones(len(pos))])[:, :3]
    want = mannequin.vertices(m.root_orient[t], m.body_pose[t], m.transl[t])
    assert np.abs(v - want).max() < 1e-4


def _export(capsys, *args):
    from primal.cli import main

    code = main(["export", *map(str, args)])
    return code, capsys.readouterr()


def test_cli_exports_every_format(body, tmp_path, capsys):
    from primal.io.export import write_amass_npz

    m = motion(frames=8)
    src = write_amass_npz(tmp_path / "gen.npz", m.transl, np.concatenate([m.root_orient[:, None], m.body_pose], 1),
                          m.betas, body)
    for ext in ("bvh", "smpl", "glb", "npz"):
        code, out = _export(capsys, src, tmp_path / f"out.{ext}", "--mesh", "convex")
        assert code == 0 and f"out.{ext}" in out.out, out.err
    assert np.abs(joints(body, read_motion(tmp_path / "out.smpl", body)) - joints(body, m)).max() < MM
    assert np.abs(joints(body, read_motion(tmp_path / "out.npz", body)) - joints(body, m)).max() < MM


def test_cli_bad_input_is_one_line_naming_the_file(body, tmp_path, capsys):
    from primal.io.export import amass_arrays

    m = motion(frames=4)
    arrays = amass_arrays(m.transl, np.concatenate([m.root_orient[:, None], m.body_pose], 1), m.betas, body)
    arrays["trans"][2, 1] = np.nan
    nan = tmp_path / "nan.npz"
    np.savez(nan, **arrays)
    unreadable = tmp_path / "broken.smpl"
    unreadable.write_bytes(b"PK\x03\x04 truncated")
    good = write_smpl(tmp_path / "good.smpl", m)
    cases = [((nan, tmp_path / "o.bvh"), "nan.npz: 'trans' contains 1 NaN/inf values"),
             ((unreadable, tmp_path / "o.bvh"), "broken.smpl:"),
             ((tmp_path / "none.bvh", tmp_path / "o.smpl"), "none.bvh: no such file"),
             ((tmp_path / "clip.fbx", tmp_path / "o.bvh"), "clip.fbx: unknown extension '.fbx'"),
             ((good, tmp_path / "o.fbx"), "o.fbx: unknown output extension '.fbx'")]
    for args, reason in cases:
        code, out = _export(capsys, *args)
        assert code == 2 and reason in out.err and len(out.err.strip().splitlines()) == 1, out.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.smpl", "good.smpl", "nan.npz"]
