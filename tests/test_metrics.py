"""Metrics (docs/evaluation.md) on hand-made motions with hand-computed answers."""
from __future__ import annotations

import math

import numpy as np
import pytest
import roma
import torch

from primal.body.rotations import mat_to_6d, yaw_matrix
from primal.eval.metrics import (
    MetricConfig, NrdfAdapter, PoseManifold, ancr, ard, asr, asr_gmd, facing_directions,
    facing_error, pose_geodesic, realism_report, target_error, velocity_error,
)

FPS = 30.0
# a standing body (x left, y up, z forward), feet joints (10, 11) at 0.02 m, every joint >= 0.02 m
REST = torch.tensor([
    [0.0, 0.95, 0.0], [0.09, 0.88, 0.0], [-0.09, 0.88, 0.0], [0.0, 1.05, 0.0],
    [0.10, 0.50, 0.0], [-0.10, 0.50, 0.0], [0.0, 1.18, 0.0], [0.10, 0.08, -0.03],
    [-0.10, 0.08, -0.03], [0.0, 1.25, 0.0], [0.10, 0.02, 0.10], [-0.10, 0.02, 0.10],
    [0.0, 1.50, 0.0], [0.07, 1.42, 0.0], [-0.07, 1.42, 0.0], [0.0, 1.62, 0.02],
    [0.18, 1.42, 0.0], [-0.18, 1.42, 0.0], [0.45, 1.42, 0.0], [-0.45, 1.42, 0.0],
    [0.70, 1.42, 0.0], [-0.70, 1.42, 0.0],
], dtype=torch.float64)
FOOT_Y = 0.02


def motion(x: torch.Tensor, foot_height: float = FOOT_Y) -> torch.Tensor:
    """The rest body translated by x(t) along world x, with its feet at ``foot_height``: (T, 22, 3)."""
    j = REST.expand(len(x), 22, 3).clone()
    j[..., 0] += x[:, None]
    j[..., 1] += foot_height - FOOT_Y
    return j


def sliding(T: int, speed: float, foot_height: float = FOOT_Y) -> torch.Tensor:
    return motion(torch.arange(T, dtype=torch.float64) * speed / FPS, foot_height)


# ---------------------------------------------------------------------------------------------- ASR

def test_static_body():
    j = motion(torch.zeros(40))
    assert asr(j).mean == 0.0
    assert asr_gmd(j).mean == 0.0
    assert ancr(j).mean == 1.0


def test_sliding_low_fast_is_skating():
    r = asr(sliding(31, 1.0, 0.02))
    assert r.mean == 1.0 and r.frames.shape == (1, 30) and bool(r.frames.all())
    assert asr_gmd(sliding(31, 1.0, 0.02)).mean == 1.0


def test_sliding_high_or_slow_is_not():
    assert asr(sliding(31, 1.0, 0.2)).mean == 0.0
    assert asr_gmd(sliding(31, 1.0, 0.2)).mean == 0.0
    assert asr(sliding(31, 0.1, 0.02)).mean == 0.0
    assert asr_gmd(sliding(31, 0.3, 0.02)).mean == 0.0  # below the variant's 0.5 m/s


def test_sliding_in_frames_10_to_19():
    t = torch.arange(31, dtype=torch.float64)
    x = (t - 9).clamp(0, 10) / FPS                      # moves 1/30 m in frames 10..19 only
    r = asr(motion(x))
    assert r.mean == 10 / 30
    assert r.frames[0].nonzero().flatten().tolist() == list(range(9, 19))  # frame t -> index t-1


def test_both_feet_needed_primal_either_foot_gmd():
    j = motion(torch.zeros(31))
    j[:, 10, 0] += torch.arange(31, dtype=torch.float64) / FPS  # only the left foot slides, 1 m/s
    assert asr(j).mean == 0.0
    assert asr_gmd(j).mean == 1.0


def test_absolute_height_primal_signed_height_gmd():
    assert asr(sliding(31, 1.0, -0.03)).mean == 1.0   # |y| < 0.05
    assert asr(sliding(31, 1.0, -0.08)).mean == 0.0   # |y| >= 0.05
    assert asr_gmd(sliding(31, 1.0, -0.08)).mean == 1.0  # signed: below the floor is contact


def test_gmd_window_average():
    t = torch.arange(31, dtype=torch.float64)
    for jump, expect_primal, expect_gmd in [(2.0, 1 / 30, 0.0), (5.0, 1 / 30, 5 / 30)]:
        x = (t >= 15).to(torch.float64) * jump / FPS     # one frame at `jump` m/s (frame 15)
        assert asr(motion(x)).mean == pytest.approx(expect_primal, abs=1e-15)
        r = asr_gmd(motion(x))
        assert r.mean == pytest.approx(expect_gmd, abs=1e-15)
        if expect_gmd:
            assert r.frames[0].nonzero().flatten().tolist() == [12, 13, 14, 15, 16]  # frames 13..17
    # truncated windows at the start: the spike at frame 1 averages over 3, 4, 5 samples
    x = (t >= 1).to(torch.float64) * 5.0 / FPS
    assert asr_gmd(motion(x)).mean == pytest.approx(3 / 30, abs=1e-15)
    cfg = MetricConfig(gmd_window=1)
    assert asr_gmd(motion(x), cfg).mean == pytest.approx(1 / 30, abs=1e-15)


# ---------------------------------------------------------------------------------------------- ANCR

def test_ancr_sinking_from_frame_k():
    T, k = 40, 25
    j = motion(torch.zeros(T))
    j[k:, :, 1] -= 0.5
    r = ancr(j)
    assert r.mean == k / T
    assert r.frames[0].nonzero().flatten().tolist() == list(range(k, T))
    j = motion(torch.zeros(T), foot_height=-0.04)          # lowest joint -0.04 > -0.05
    assert ancr(j).mean == 1.0


# ---------------------------------------------------------------------------------------------- batching

def test_batched_unbatched_and_ragged_agree():
    t = torch.arange(31, dtype=torch.float64)
    seqs = [sliding(31, 1.0), sliding(31, 0.1), motion((t - 9).clamp(0, 10) / FPS)]
    seqs[1][20:, :, 1] -= 0.3
    batch = torch.stack(seqs)
    for fn in (asr, asr_gmd, ancr):
        b = fn(batch)
        singles = torch.cat([fn(s).values for s in seqs])
        assert torch.equal(b.values, singles)
        assert b.mean == pytest.approx(float(singles.mean()))
        assert fn(batch.numpy()).mean == b.mean                   # numpy input
        assert torch.equal(fn([seqs[0], seqs[1][:25], seqs[2]]).values[[0, 2]], singles[[0, 2]])
    assert asr(batch).values.tolist() == [1.0, 0.0, 10 / 30]


# ---------------------------------------------------------------------------------------------- control

def test_velocity_error():
    T = 90
    t = torch.arange(T, dtype=torch.float64)
    x = torch.where(t < 30, 0.5 * t / FPS, 0.5 + (t - 30) / FPS)  # 0.5 m/s then 1 m/s from frame 30
    j = motion(x)
    assert velocity_error(j, [1.0, 0.0]).mean == pytest.approx(0.0, abs=1e-12)
    assert velocity_error(j, [0.0, 1.0]).mean == pytest.approx(math.sqrt(2), abs=1e-12)
    assert velocity_error(j, [4.0, 0.0]).mean == pytest.approx(3.0, abs=1e-12)
    xz = torch.stack([x, torch.zeros_like(x)], -1)
    assert velocity_error(xz, [4.0, 0.0]).mean == pytest.approx(3.0, abs=1e-12)
    assert velocity_error(j, [0.5, 0.0], start_frame=0).mean > 0.3
    b = velocity_error(torch.stack([j, j]), torch.tensor([[1.0, 0.0], [4.0, 0.0]]))
    assert b.values.tolist() == pytest.approx([0.0, 3.0], abs=1e-12)
    with pytest.raises(ValueError):
        velocity_error(j[:31], [1.0, 0.0])


def rotated(phi: torch.Tensor) -> torch.Tensor:
    """The rest body turned about +y by phi(t): facing (sin phi, cos phi) in (x, z)."""
    return torch.einsum("tab,jb->tja", yaw_matrix(phi), REST)


def test_facing_error():
    T = 60
    phi = torch.zeros(T, dtype=torch.float64)
    phi[30:] = math.pi / 2
    j = rotated(phi)
    assert facing_directions(j)[0, -1].tolist() == pytest.approx([1.0, 0.0], abs=1e-12)
    assert facing_error(j, [1.0, 0.0]).mean == pytest.approx(0.0, abs=1e-12)
    assert facing_error(j, [3.0, 0.0], mode="l2").mean == pytest.approx(0.0, abs=1e-12)
    j0 = rotated(torch.zeros(T, dtype=torch.float64))             # faces +z
    assert facing_error(j0, [1.0, 0.0]).mean == pytest.approx(math.pi / 2, abs=1e-12)
    assert facing_error(j0, [1.0, 0.0], mode="l2").mean == pytest.approx(math.sqrt(2), abs=1e-12)
    assert facing_error(j0, [0.0, -1.0]).mean == pytest.approx(math.pi, abs=1e-12)
    assert facing_error(j0, [1.0, 1.0]).mean == pytest.approx(math.pi / 4, abs=1e-12)
    # from frame 0 on, half the frames are off by 90 degrees
    assert facing_error(j, [1.0, 0.0], start_frame=0).mean == pytest.approx(math.pi / 4, abs=1e-12)


def test_target_error():
    j = sliding(60, 1.0)                                           # pelvis x(t) = t / 30
    assert target_error(j, [1.0, 0.0]).mean == pytest.approx(0.0, abs=1e-12)
    assert target_error(j, [0.0, 1.0]).mean == pytest.approx(1.0, abs=1e-12)
    assert target_error(j, [1.0, 1.0]).mean == pytest.approx(1.0, abs=1e-12)
    assert target_error(j, [3.0, 0.0]).mean == pytest.approx(3.0 - 59 / 30, abs=1e-12)
    j2 = j.clone()
    j2[..., 2] += 5.0                                              # start position is subtracted
    b = target_error(torch.stack([j, j2]), torch.tensor([[1.0, 0.0], [0.0, 1.0]]))
    assert b.values.tolist() == pytest.approx([0.0, 1.0], abs=1e-12)


# ---------------------------------------------------------------------------------------------- ARD

def random_poses(n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    aa = torch.randn(n, 21, 3, generator=g, dtype=torch.float64)
    return roma.rotvec_to_unitquat(aa)                            # (n, 21, 4) xyzw


def test_ard_identical_poses_zero():
    ref = random_poses(200, 0)
    man = PoseManifold(ref)
    q = ref[:60].reshape(2, 30, 21, 4)
    r = ard(q, man)
    assert r.values.shape == (2,) and r.frames.shape == (2, 30)
    assert r.mean == pytest.approx(0.0, abs=1e-6)
    assert ard(-q, man).mean == pytest.approx(0.0, abs=1e-6)     # q and -q: the same rotation
    d, idx = man.distance(q[0], return_index=True)
    assert idx.tolist() == list(range(30))


def test_ard_known_rotation_offset():
    ref = random_poses(300, 1)
    alpha = 0.2
    axis = torch.tensor([1.0, 2.0, -0.5], dtype=torch.float64)
    offset = roma.rotvec_to_unitquat(alpha * axis / axis.norm())
    q_all = roma.quat_product(ref[7], offset.expand(21, 4))       # every joint off by alpha
    q_one = ref[7].clone()
    q_one[5] = roma.quat_product(ref[7, 5], roma.rotvec_to_unitquat(0.3 * axis / axis.norm()))
    man = PoseManifold(ref)
    man_sum = PoseManifold(ref, joint_reduce="sum")
    d, idx = man.distance(q_all, return_index=True)
    assert float(d) == pytest.approx(alpha, abs=1e-6) and int(idx) == 7
    assert float(man.distance(q_one)) == pytest.approx(0.3 / 21, abs=1e-6)
    assert float(man_sum.distance(q_one)) == pytest.approx(0.3, abs=1e-6)
    assert float(pose_geodesic(q_all, ref[7])) == pytest.approx(alpha, abs=1e-9)


def test_ard_representations_and_search_agree():
    ref = random_poses(500, 2)
    q = random_poses(40, 3) * 0.1 + ref[:40] * 0.9               # near some reference poses
    q = q / q.norm(dim=-1, keepdim=True)
    man = PoseManifold(ref, query_chunk=7, reference_chunk=50, candidates=8)
    d = man.distance(q)
    brute = pose_geodesic(q[:, None].expand(40, 500, 21, 4), ref[None].expand(40, 500, 21, 4))
    assert torch.allclose(d, brute.min(dim=1).values, atol=1e-6)
    assert torch.allclose(man.distance(q, exact=True), brute.min(dim=1).values, atol=1e-6)
    # far queries too: the exact scan and a full candidate list agree with brute force
    far = random_poses(10, 4)
    brute_far = pose_geodesic(far[:, None].expand(10, 500, 21, 4), ref[None].expand(10, 500, 21, 4))
    full = PoseManifold(ref, candidates=500, reference_chunk=64)
    assert torch.allclose(full.distance(far), brute_far.min(dim=1).values, atol=1e-6)
    assert torch.allclose(man.distance(far, exact=True), brute_far.min(dim=1).values, atol=1e-6)
    # the same poses as matrices, 6D, axis-angle, wxyz quaternions
    mats = roma.unitquat_to_rotmat(q)
    man_m = PoseManifold(roma.unitquat_to_rotmat(ref).numpy())
    for poses, kw in [(mats, {}), (mat_to_6d(mats), {}), (roma.rotmat_to_rotvec(mats), {}),
                      (q[..., [3, 0, 1, 2]], {"quat_order": "wxyz"})]:
        assert torch.allclose(man_m.distance(poses, **kw), d, atol=1e-6)
    with pytest.raises(ValueError, match="body joints 1..21"):
        man.distance(torch.zeros(5, 22, 4))


def test_manifold_subsample():
    ref = random_poses(1000, 5)
    man = PoseManifold(ref, max_poses=100, seed=3)
    assert len(man) == 100 and man.total_poses == 1000
    idx = man.source_indices
    assert idx.unique().numel() == 100
    d, i = man.distance(ref[idx[:10]], return_index=True)
    assert torch.allclose(d, torch.zeros(10, dtype=torch.float64), atol=1e-6)
    assert torch.equal(i, torch.arange(10))
    again = PoseManifold(ref, max_poses=100, seed=3)
    assert torch.equal(again.source_indices, idx)


class OneMinusAbsW(torch.nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:    # (N, 21, 4) wxyz -> (N, 1)
        return (1.0 - x[..., 0].abs()).sum(-1, keepdim=True)


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # torch.jit is deprecated in torch 2.13
def test_nrdf_adapter(tmp_path):
    missing = tmp_path / "nrdf_model.pt"
    with pytest.raises(FileNotFoundError, match="nrdf_model.pt"):
        NrdfAdapter(missing)
    torch.jit.script(OneMinusAbsW()).save(str(missing))
    ad = NrdfAdapter(missing)
    q = random_poses(24, 6).reshape(2, 12, 21, 4)
    expect = (1.0 - q[..., 3].abs()).sum(-1)                     # xyzw: w is the last
    got = ad.distance(q)
    assert got.shape == (2, 12)
    assert torch.allclose(got, expect, atol=1e-5)
    r = ard(q, ad)
    assert r.values.tolist() == pytest.approx(expect.mean(1).tolist(), abs=1e-5)
    # a plain callable on axis-angle input, returning a tuple
    ad2 = NrdfAdapter(lambda x: (x.norm(dim=-1),), input_rep="aa", batch_size=5)
    aa = roma.unitquat_to_rotvec(q)
    assert torch.allclose(ad2.distance(q), aa.reshape(2, 12, 63).norm(dim=-1), atol=1e-5)


# ---------------------------------------------------------------------------------------------- summary

def test_realism_report_carries_thresholds():
    t = torch.arange(31, dtype=torch.float64)
    batch = torch.stack([sliding(31, 1.0), motion((t - 9).clamp(0, 10) / FPS)])
    s = realism_report(batch)
    assert s["asr"] == pytest.approx((1.0 + 10 / 30) / 2)
    assert s["ancr"] == 1.0 and s["num_sequences"] == 2 and s["num_frames"] == 31
    c = s["config"]
    assert (c["fps"], c["foot_joints"], c["contact_height"], c["skate_speed"],
            c["penetration_height"], c["gmd_skate_speed"], c["gmd_window"]) == \
        (30.0, [10, 11], 0.05, 0.15, -0.05, 0.5, 5)
    assert "ard" not in s
    ref = random_poses(50, 7)
    poses = torch.cat([ref, ref[:12]]).reshape(2, 31, 21, 4)
    s2 = realism_report(batch, MetricConfig(skate_speed=2.0), poses=poses,
                        pose_distance=PoseManifold(ref), per_sequence=True)
    assert s2["asr"] == 0.0 and s2["config"]["skate_speed"] == 2.0
    assert s2["ard"] == pytest.approx(0.0, abs=1e-6)
    assert s2["ard_model"]["reference_poses"] == 50 and len(s2["asr_per_sequence"]) == 2
    with pytest.raises(ValueError):
        realism_report(batch, poses=ref)


def test_config_validation():
    with pytest.raises(ValueError):
        MetricConfig(up_axis=3)
    with pytest.raises(ValueError):
        asr(torch.zeros(1, 22, 3))
    assert np.isclose(MetricConfig().fps, 30.0)
