"""BVH skeletons beyond CMU: 100STYLE, LAFAN1 and a user's joint map, each read exactly (rest pose, a
walk cycle), round-tripped through `primal export` to BVH and back, and through `prepare`."""
from __future__ import annotations

import numpy as np
import pytest
import torch
import yaml

from primal import cli
from primal.body.models import MannequinBody
from primal.body.skeleton import JOINT_NAMES
from primal.data.bvh import parse_bvh, read_bvh, read_joint_map
from primal.data.errors import MotionFileError
from primal.data.loading import load_motion
from primal.data.prepare import prepare_store

from bvh_files import CUSTOM, rest_pose, rest_skeleton, true_joints, walk_cycle, write_bvh, write_custom_map

SKELETONS = ("100style", "lafan1", "custom")
MM = 1e-3


@pytest.fixture(scope="module")
def body():
    return MannequinBody()


@pytest.fixture(scope="module")
def joint_map(tmp_path_factory):
    return write_custom_map(tmp_path_factory.mktemp("map") / "custom_map.yaml")


def fk(body, m) -> np.ndarray:
    with torch.no_grad():
        return body.joints(torch.zeros(10), torch.from_numpy(m.transl), torch.from_numpy(m.root_orient),
                           torch.from_numpy(m.body_pose)).numpy()


def names_of(skeleton: str, joint_map) -> tuple[str, ...] | None:
    return read_joint_map(joint_map) if skeleton == "custom" else None


@pytest.mark.parametrize("skeleton", SKELETONS)
@pytest.mark.parametrize("pose", ["rest", "walk"])
def test_each_skeleton_reads_exactly(body, joint_map, tmp_path, skeleton, pose):
    """The read motion's SMPL-X joints are the file's own joint positions (cm -> m from the leg length);
    the rest pose reads as zero rotations; the note names the convention."""
    rest, _ = rest_skeleton(body)
    root, euler = rest_pose(rest) if pose == "rest" else walk_cycle(rest)
    path = write_bvh(tmp_path / f"{skeleton}.bvh", body, skeleton, root, euler)
    m = read_bvh(path, body, joint_map=names_of(skeleton, joint_map))
    assert m.num_frames == len(root) and "0.01 m per BVH unit" in m.notes[0]
    assert ("user-mapped" if skeleton == "custom" else skeleton) in m.notes[0]
    np.testing.assert_allclose(fk(body, m), true_joints(body, root, euler), atol=2e-5)
    if pose == "rest":
        np.testing.assert_allclose(m.body_pose, 0.0, atol=1e-6)
    if skeleton == "100style":
        assert "Chest3" in parse_bvh(path).names  # the intermediate joint folded into Chest4's global


@pytest.mark.parametrize("skeleton", SKELETONS)
def test_export_round_trip(body, joint_map, tmp_path, skeleton):
    """`primal export` of each skeleton's walk to BVH (Mixamo names) reads back within 1 mm."""
    rest, _ = rest_skeleton(body)
    root, euler = walk_cycle(rest)
    src = write_bvh(tmp_path / f"{skeleton}.bvh", body, skeleton, root, euler)
    out = tmp_path / "exported.bvh"
    extra = ["--joint-map", str(joint_map)] if skeleton == "custom" else []
    assert cli.main(["export", str(src), str(out), *extra]) == 0
    back = load_motion(out, body, fps=None)
    assert "mixamo" in back.notes[0]
    assert np.abs(fk(body, back) - true_joints(body, root, euler)).max() < MM


def test_prepare_reads_every_skeleton(body, joint_map, tmp_path):
    """One data root mixing CMU, 100STYLE, LAFAN1 and a user-mapped skeleton: all accepted with the
    map; without it the custom file alone is rejected, with a reason that says how to pass one."""
    rest, _ = rest_skeleton(body)
    root, euler = walk_cycle(rest)
    data = tmp_path / "data"
    for i, skeleton in enumerate(("cmu", *SKELETONS)):
        (data / ("test" if i == 0 else "walks")).mkdir(parents=True, exist_ok=True)
        write_bvh(data / ("test" if i == 0 else "walks") / f"{skeleton}.bvh", body, skeleton, root, euler)
    report = prepare_store(data, tmp_path / "store", body, ["walks"], ["test"], progress=False,
                           joint_map=read_joint_map(joint_map))
    assert report["accepted"] == 4 and report["rejected_count"] == 0, report["rejected"]
    report = prepare_store(data, tmp_path / "store2", body, ["walks"], ["test"], progress=False)
    assert report["accepted"] == 3 and [r["file"] for r in report["rejected"]] == ["walks/custom.bvh"]
    reason = report["rejected"][0]["reason"]
    assert "unknown skeleton" in reason and "bvh.joint_map=" in reason and "b_LeftHip" in reason
    assert all(n in reason for n in JOINT_NAMES)


def test_unknown_skeleton_error_is_one_line_and_says_what_to_do(body, tmp_path):
    rest, _ = rest_skeleton(body)
    path = write_bvh(tmp_path / "odd.bvh", body, "custom", *rest_pose(rest))
    with pytest.raises(MotionFileError) as e:
        load_motion(path, body)
    msg = str(e.value)
    assert msg.count(str(path)) == 1 and "\n" not in msg
    assert "names (b_Pelvis" in msg and "pass bvh.joint_map=" in msg and "left_collar" in msg


@pytest.mark.parametrize("broken, reason", [
    ({"b_Pelvis": "hips"}, "not SMPL-X body joints: hips"),
    ({n: j for n, j in zip(CUSTOM[:-1], JOINT_NAMES[:-1])}, "leaves out SMPL-X joints: right_wrist"),
    ({**dict(zip(CUSTOM, JOINT_NAMES)), "Extra": "pelvis"}, "mapped more than once: pelvis (b_Pelvis, Extra)"),
    (["b_Pelvis"], "a YAML mapping"),
])
def test_bad_joint_maps_are_refused(tmp_path, broken, reason):
    path = tmp_path / "map.yaml"
    path.write_text(yaml.safe_dump(broken, sort_keys=False))
    with pytest.raises(MotionFileError) as e:
        read_joint_map(path)
    assert str(path) in str(e.value) and reason in str(e.value) and "\n" not in str(e.value)


def test_a_map_whose_names_the_file_lacks(body, joint_map, tmp_path):
    """A map for another skeleton does not stop a built-in one from reading; an unmatched file says
    which of the map's names it lacks."""
    rest, _ = rest_skeleton(body)
    lafan = write_bvh(tmp_path / "lafan1.bvh", body, "lafan1", *rest_pose(rest))
    assert "lafan1" in read_bvh(lafan, body, joint_map=read_joint_map(joint_map)).notes[0]
    text = (tmp_path / "odd.bvh")
    text.write_text(write_bvh(tmp_path / "c.bvh", body, "custom", *rest_pose(rest)).read_text().replace(
        "b_LeftKnee", "b_KneeL"))
    with pytest.raises(MotionFileError, match="the joint map's names it lacks: b_LeftKnee"):
        read_bvh(text, body, joint_map=read_joint_map(joint_map))
