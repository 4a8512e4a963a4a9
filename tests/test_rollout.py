"""Rollout, post-processing, impulses and CBG, with fast fakes (no trained model)."""
from __future__ import annotations

import gc
import math
import tracemalloc
from pathlib import Path

import pytest
import torch

from primal.body.models import MannequinBody
from primal.body.rotations import aa_to_mat, mat_to_6d, sixd_to_mat, yaw_matrix
from primal.motion import canonical as cn
from primal.motion.layout import LAYOUT
from primal.motion.states import joints_of_states
from primal.rollout import postprocess as pp
from primal.rollout.generator import Rollout, RolloutConfig, RolloutError
from primal.rollout.guidance import Guidance, GuidanceTarget, goal_to_canonical
from primal.rollout.impulses import Impulse, ImpulseTerm, apply_impulse, impulses_from_mapping, load_impulses

D = LAYOUT.dim
N = 15
ROOT = Path(__file__).resolve().parents[1]
torch.set_default_dtype(torch.float32)


@pytest.fixture(scope="module")
def body():
    return MannequinBody()


def initial_frames(body, b, speed=0.04, seed=0, height=0.3):
    """Two world frames of B random bodies walking forward (along their own facing) at ``speed``."""
    g = torch.Generator().manual_seed(seed)
    betas = torch.randn(b, 10, generator=g)
    root = yaw_matrix(torch.rand(b, generator=g) * 2 * math.pi) @ aa_to_mat(0.1 * torch.randn(b, 3, generator=g))
    pose = aa_to_mat(0.15 * torch.randn(b, 21, 3, generator=g))
    rot = torch.cat([root[:, None], pose], 1)
    t0 = torch.randn(b, 3, generator=g) * torch.tensor([1.0, 0.0, 1.0]) + torch.tensor([0.0, height, 0.0])
    fwd = cn.canonical_frame(body.joints_from_rotmats(betas, t0, rot)).rot[:, :, 2]
    return torch.stack([t0, t0 + speed * fwd], 1), torch.stack([rot, rot], 1), betas


class MotionModel:
    """Deterministic plausible continuation of the seed, ignoring x_t: the seed's body moves
    rigidly with its pelvis velocity (horizontal part), turning by ``omega`` rad/frame about the
    pelvis, drifting up by ``lift`` m/frame; joints are FK, velocities their forward differences.
    ``joint_bias`` is added to the joint channel, ``offset`` to every channel."""

    horizon = N

    def __init__(self, body, betas, omega=0.0, lift=0.0, joint_bias=0.0, offset=0.0, vel_scale=1.0,
                 record=False):
        self.body, self.betas = body, betas
        self.pelvis = body.pelvis_rest(betas)
        self.omega, self.lift, self.joint_bias, self.offset, self.vel_scale = omega, lift, joint_bias, offset, vel_scale
        self.record = record
        self.seeds: list[torch.Tensor] = []
        self._last_seed = None

    def __call__(self, x_t, t, seed):
        if self.record and (self._last_seed is None or not torch.equal(self._last_seed, seed)):
            self.seeds.append(seed.clone())
            self._last_seed = self.seeds[-1]
        b = seed.shape[0]
        i = torch.arange(N + 1, dtype=seed.dtype)
        rot0 = sixd_to_mat(LAYOUT.get_rot6d(seed))  # (B, 22, 3, 3)
        v = LAYOUT.get_vels(seed)[:, 0] / self.vel_scale
        v = torch.stack([v[:, 0], torch.full_like(v[:, 0], self.lift), v[:, 2]], -1)
        root = yaw_matrix(i * self.omega)[None] @ rot0[:, None, 0]  # (B, N+1, 3, 3)
        rot = torch.cat([root[:, :, None], rot0[:, None, 1:].expand(b, N + 1, 21, 3, 3)], 2)
        transl = LAYOUT.get_transl(seed)[:, None] + i[None, :, None] * v[:, None]
        joints = self.body.joints_from_rotmats(self.betas[:, None], transl, rot)  # (B, N+1, 22, 3)
        vels = (joints[:, 1:] - joints[:, :-1]) * self.vel_scale
        x = LAYOUT.pack(transl[:, :N], mat_to_6d(rot[:, :N]), joints[:, :N] + self.joint_bias, vels)
        return x + self.offset


class GlideModel:
    """Cheapest plausible continuation (no FK): the seed translated by its pelvis velocity."""

    horizon = N

    def __call__(self, x_t, t, seed):
        i = torch.arange(N, dtype=seed.dtype)[None, :, None]
        v = LAYOUT.get_vels(seed)[:, None, 0]  # (B, 1, 3)
        x = seed[:, None].repeat(1, N, 1)
        x[..., LAYOUT.transl] += i * v
        x[..., LAYOUT.joints] += (i * v).repeat(1, 1, 22)
        return x


class NanModel(MotionModel):
    """Poisons sequence ``seq`` from segment ``segment`` on (K model calls per segment)."""

    def __init__(self, *a, seq=1, segment=2, steps=2, **k):
        super().__init__(*a, **k)
        self.seq, self.segment, self.steps, self.calls = seq, segment, steps, 0

    def __call__(self, x_t, t, seed):
        x = super().__call__(x_t, t, seed)
        if self.calls // self.steps >= self.segment:
            x[self.seq, 3:, 100] = float("nan")
        self.calls += 1
        return x


class FakeSampler:
    """Interface of primal.diffusion.sampler.DDPMSampler: K calls of the model, guidance applied
    to x0_hat for t > 0 with a fixed step."""

    def __init__(self, guidance_step=0.0, record=False):
        self.guidance_step, self.record = guidance_step, record
        self.guidances: list = []

    def sample(self, model, seed, num_steps, generator=None, guidance=None):
        if self.record:
            self.guidances.append(guidance)
        b = seed.shape[0]
        x = torch.randn(b, model.horizon, seed.shape[-1], generator=generator, dtype=seed.dtype)
        shift = torch.zeros_like(x)  # the fakes ignore x_t: carry the guidance shifts along
        for k in reversed(range(num_steps)):
            t = torch.full((b,), k, dtype=torch.long)
            x = model(x, t, seed) + shift
            if guidance is not None and k > 0:
                g = guidance(x, t)
                if g is not None:
                    shift = shift + self.guidance_step * g
                    x = x + self.guidance_step * g
        return x


def make_rollout(body, betas, cfg=None, model=None, sampler=None, **model_kw):
    cfg = cfg or RolloutConfig(num_steps=2)
    model = model or MotionModel(body, betas, vel_scale=cfg.vel_scale, **model_kw)
    return Rollout(model, sampler or FakeSampler(), body, cfg)


# --- post-processing ----------------------------------------------------------------------------
def random_states(body, b=3, n=N, seed=0):
    g = torch.Generator().manual_seed(seed)
    betas = torch.randn(b, 10, generator=g)
    rot = aa_to_mat(0.3 * torch.randn(b, n, 22, 3, generator=g))
    transl = torch.randn(b, n, 3, generator=g)
    joints = body.joints_from_rotmats(betas[:, None], transl, rot)
    x = LAYOUT.pack(transl, mat_to_6d(rot), joints + 0.01 * torch.randn(joints.shape, generator=g),
                    torch.randn(b, n, 22, 3, generator=g) * 0.02)
    return x, betas


def test_reproject_seed_changes_only_joints(body):
    x, betas = random_states(body, n=1)
    seed = x[:, 0]
    out = pp.reproject_seed(seed, body, betas)
    other = torch.ones(D, dtype=torch.bool)
    other[LAYOUT.joints] = False
    assert torch.equal(out[:, other], seed[:, other])
    fk = body.joints_from_rotmats(betas, LAYOUT.get_transl(seed), sixd_to_mat(LAYOUT.get_rot6d(seed)))
    torch.testing.assert_close(LAYOUT.get_joints(out), fk)
    assert not torch.allclose(LAYOUT.get_joints(out), LAYOUT.get_joints(seed))


@pytest.mark.parametrize("height", [0.01, "per-sequence"])
def test_snap_to_ground(body, height):
    x, betas = random_states(body)
    h = torch.tensor([0.01, -0.3, 0.5]) if height == "per-sequence" else height
    out, shift = pp.snap_to_ground(x, body, betas, h, return_shift=True)
    lowest = joints_of_states(out, body, betas)[..., 1].flatten(1).amin(1)
    torch.testing.assert_close(lowest, torch.as_tensor(h).expand(3).float(), atol=1e-5, rtol=0)
    changed = torch.zeros(D, dtype=torch.bool)
    changed[LAYOUT.transl.start + 1] = True
    changed[LAYOUT.joints.start + 1: LAYOUT.joints.stop: 3] = True
    assert torch.equal(out[..., ~changed], x[..., ~changed])
    diff = out[..., changed] - x[..., changed]  # one shift per sequence, all frames, transl and joints
    torch.testing.assert_close(diff, shift[:, None, None].expand_as(diff), atol=1e-6, rtol=0)


def test_inertialize(body):
    x, _ = random_states(body)
    seed = x[:, 0] + torch.randn(3, D) * 0.1
    seed[:, :50] = x[:, 0, :50]  # no offset on these dims -> untouched
    out = pp.inertialize(x, seed, w=10.0, fps=30)
    assert torch.equal(out[:, 0], seed)
    torch.testing.assert_close(out[..., :50], x[..., :50])
    f = (1 + 10 * torch.arange(N) / 30) * torch.exp(-10 * torch.arange(N) / 30)
    torch.testing.assert_close(out, x - (x[:, 0] - seed)[:, None] * f[None, :, None])
    assert (out[:, -1] - x[:, -1]).abs().max() < 0.06 * (x[:, 0] - seed).abs().max()


# --- impulses -----------------------------------------------------------------------------------
RELEASE_IMPULSES = {
    "left_kick": ([4, 7], (0.0, 0.0, 0.5)),
    "right_kick": ([5, 8], (0.0, 0.0, 0.5)),
    "run_forward": ([0, 12, 16, 17], (0.0, 0.0, 0.5)),
    "flip_back": ([15], (0.0, 0.0, -1.0)),
    "roll_forward": ([15, 16, 17, 18, 19], (0.0, -0.5, 0.5)),
}


def test_impulse_config_matches_spec():
    lib = load_impulses(ROOT / "conf/control/impulses.yaml")
    assert set(lib) == set(RELEASE_IMPULSES)
    for name, (joints, vel) in RELEASE_IMPULSES.items():
        (term,) = lib[name].terms
        assert list(term.joints) == joints and term.velocity == vel and term.unit == "m/frame"


@pytest.mark.parametrize("name", list(RELEASE_IMPULSES))
@pytest.mark.parametrize("vel_scale", [1.0, 30.0])
def test_apply_impulse_exact_joints(name, vel_scale):
    lib = load_impulses(ROOT / "conf/control/impulses.yaml")
    seed = torch.randn(4, D)
    out = apply_impulse(seed, lib[name], vel_unit_scale=vel_scale)
    joints, vel = RELEASE_IMPULSES[name]
    expect = seed.clone()
    for j in joints:
        expect[:, LAYOUT.vels.start + 3 * j: LAYOUT.vels.start + 3 * j + 3] += torch.tensor(vel) * vel_scale
    torch.testing.assert_close(out, expect, rtol=0, atol=1e-6)
    changed = (out != seed).any(0)
    assert changed.nonzero().flatten().tolist() == sorted(
        LAYOUT.vels.start + 3 * j + c for j in joints for c in range(3) if vel[c] != 0)


def test_apply_impulse_per_sequence_and_units():
    kick = Impulse("k", (ImpulseTerm((4,), (0.0, 0.0, 0.5)),))
    push = impulses_from_mapping({"p": [{"joints": ["head"], "velocity": [3.0, 0, 0], "unit": "m/s"},
                                        {"joints": [15, 0], "velocity": [0.1, 0, 0]}]})["p"]
    seed = torch.zeros(3, D)
    out = apply_impulse(seed, [kick, None, push])
    v = LAYOUT.get_vels(out)
    assert v[0, 4, 2] == 0.5 and (v[0].abs().sum() == 0.5)
    assert v[1].abs().sum() == 0
    torch.testing.assert_close(v[2, 15], torch.tensor([0.2, 0.0, 0.0]))  # 3 m/s = 0.1 m/frame, + 0.1
    torch.testing.assert_close(v[2, 0], torch.tensor([0.1, 0.0, 0.0]))
    assert v[2].abs().sum() == pytest.approx(0.3)


@pytest.mark.parametrize("joints", [[22], [-1], ["left_pinky"], [2.5]])
def test_unknown_impulse_joint_is_a_clear_error(joints):
    with pytest.raises(ValueError, match="unknown joint"):
        impulses_from_mapping({"bad": [{"joints": joints, "velocity": [0, 0, 1]}]})
    with pytest.raises(ValueError, match="bad"):
        impulses_from_mapping({"bad": [{"joints": joints, "velocity": [0, 0, 1]}]})


def test_bad_impulse_unit_and_velocity():
    with pytest.raises(ValueError, match="unit"):
        impulses_from_mapping({"x": [{"joints": [1], "velocity": [0, 0, 1], "unit": "km/h"}]})
    with pytest.raises(ValueError, match="velocity"):
        impulses_from_mapping({"x": [{"joints": [1], "velocity": [0, 1]}]})


# --- guidance -----------------------------------------------------------------------------------
def autograd_grads(guid: Guidance, x0):
    x = x0.clone().requires_grad_(True)
    out = {}
    for name, loss in guid.losses(x).items():
        (gr,) = torch.autograd.grad(loss.sum(), x)
        out[name] = gr
    return out


GOALS = [
    dict(move_goal=torch.tensor([0.0, 0.0, 0.05])),
    dict(move_goal=torch.randn(4, 3) * 0.05, horizontal=True),
    dict(move_goal=torch.randn(4, 2) * 0.1),  # xz part only
    dict(facing_goal=torch.tensor([1.0, 0.0, 0.0])),
    dict(facing_goal=torch.randn(4, 3)),
    dict(facing_goal=torch.randn(4, 2)),
    dict(move_goal=torch.randn(4, 3) * 0.1, facing_goal=torch.tensor([0.0, 0.0, -1.0])),
]


@pytest.mark.parametrize("goal", range(len(GOALS)))
@pytest.mark.parametrize("exact", [False, True])
def test_cbg_analytic_gradients_equal_autograd(goal, exact):
    torch.manual_seed(goal)
    x0 = torch.randn(4, N, D, dtype=torch.float64) * 0.3
    guid = Guidance(**GOALS[goal], exact_mean_gradient=exact)
    auto = autograd_grads(guid, x0)
    factor = 1.0 if exact else 22 * N  # the release drops 1/(22N) of dL_move
    g = torch.zeros_like(x0)
    if "move" in auto:
        torch.testing.assert_close(guid.move_grad(x0), auto["move"] * factor)
        g -= 50.0 * auto["move"] * factor
    if "facing" in auto:
        torch.testing.assert_close(guid.facing_grad(x0), auto["facing"])
        g -= 25.0 * auto["facing"]
    torch.testing.assert_close(guid(x0, torch.zeros(4, dtype=torch.long)), g)
    # a small step along g lowers the loss
    before = sum(v.sum() for v in guid.losses(x0).values())
    after = sum(v.sum() for v in guid.losses(x0 + 1e-5 * g).values())
    assert after < before


def test_cbg_touches_only_velocity_and_last_hips():
    x0 = torch.randn(2, N, D)
    g = Guidance(move_goal=torch.tensor([0.0, 0.0, 0.1]), facing_goal=torch.tensor([1.0, 0, 0]))(x0, None)
    nz = g.abs().sum(0) != 0  # (N, D)
    assert not nz[:, : LAYOUT.joints.start].any()
    hips = [LAYOUT.joints.start + 3 * j + c for j in (1, 2) for c in (0, 2)]
    assert sorted(nz[:, LAYOUT.joints].nonzero()[:, 1].add(LAYOUT.joints.start).unique().tolist()) == hips
    assert nz[:-1, LAYOUT.joints].sum() == 0
    assert nz[:, LAYOUT.vels].all()
    assert Guidance()(x0, None) is None


def test_goal_to_canonical():
    yaw = torch.tensor([0.3, 2.0])
    frame = cn.Frame(rot=yaw_matrix(yaw), origin=torch.randn(2, 3))
    fwd_world = frame.rot[:, :, 2]  # the frame's forward axis in world
    v = goal_to_canonical(fwd_world * 3.0, frame, vel_scale=1.0)  # 3 m/s forward
    torch.testing.assert_close(v, torch.tensor([[0.0, 0.0, 0.1]] * 2))
    v30 = goal_to_canonical(fwd_world * 3.0, frame, vel_scale=30.0)
    torch.testing.assert_close(v30, torch.tensor([[0.0, 0.0, 3.0]] * 2))
    left = goal_to_canonical(frame.rot[:, :, 0] * 2 + torch.tensor([0.0, 5.0, 0.0]), frame, kind="direction")
    torch.testing.assert_close(left, torch.tensor([[1.0, 0.0, 0.0]] * 2))


# --- the rollout --------------------------------------------------------------------------------
@pytest.mark.parametrize("num_frames", [1, 13, 14, 15, 29, 100])
def test_exact_frame_count_and_finite(body, num_frames):
    transl, rot, betas = initial_frames(body, 2)
    ro = make_rollout(body, betas, omega=0.03)
    res = ro.generate(transl, rot, betas, num_frames)
    assert res.transl.shape == (2, num_frames, 3)
    assert res.rotations.shape == (2, num_frames, 22, 3, 3)
    assert res.joints.shape == (2, num_frames, 22, 3)
    for t in (res.transl, res.rotations, res.joints):
        assert torch.isfinite(t).all()
    assert res.timing["segments"] == math.ceil(num_frames / 14)
    assert set(res.timing) >= {"canonicalize_s", "denoise_s", "postprocess_s"}


def test_generate_equals_segments_and_aa_output(body):
    transl, rot, betas = initial_frames(body, 2)
    cfg = RolloutConfig(num_steps=1, rotations="aa")
    ro = make_rollout(body, betas, cfg, omega=0.02)
    res = ro.generate(transl, rot, betas, 40)
    segs = list(ro.segments(transl, rot, betas, 40))
    assert [s.num_frames for s in segs] == [14, 14, 12] and [s.start for s in segs] == [0, 14, 28]
    torch.testing.assert_close(res.joints, torch.cat([s.joints for s in segs], 1))
    assert res.rotations.shape == (2, 40, 22, 3)
    fk = body.joints_from_rotmats(betas[:, None], res.transl, aa_to_mat(res.rotations))
    torch.testing.assert_close(res.joints, fk, atol=1e-5, rtol=0)
    for s in segs:
        assert s.timing.denoise >= 0 and s.timing.total >= s.timing.denoise


def test_first_frame_is_input_frame_lifted_to_1cm(body):
    transl, rot, betas = initial_frames(body, 3, height=0.7)
    res = make_rollout(body, betas).generate(transl, rot, betas, 20)
    j_in = body.joints_from_rotmats(betas[:, None], transl, rot)
    shift = 0.01 - j_in[..., 1].flatten(1).amin(1)
    torch.testing.assert_close(res.transl[:, 0], transl[:, 0] + torch.stack(
        [torch.zeros(3), shift, torch.zeros(3)], -1), atol=1e-5, rtol=0)
    torch.testing.assert_close(res.rotations[:, 0], rot[:, 0], atol=1e-5, rtol=0)


@pytest.mark.parametrize("snap,inert", [(True, True), (False, False), (True, False)])
def test_segment_boundaries_continuous(body, snap, inert):
    transl, rot, betas = initial_frames(body, 3)
    cfg = RolloutConfig(num_steps=2, snap=snap, inertialize=inert)
    res = make_rollout(body, betas, cfg, omega=0.03).generate(transl, rot, betas, 100)
    step = (res.joints[:, 1:] - res.joints[:, :-1]).norm(dim=-1).amax(-1)  # (B, F-1) largest joint move
    boundary = torch.zeros(99, dtype=torch.bool)
    boundary[13::14] = True  # frame 14k-1 -> 14k
    assert step[:, boundary].max() <= 1.2 * step[:, ~boundary].max() + 1e-4
    # the walk goes on: about 0.04 m/frame of pelvis speed throughout
    pel = res.joints[:, :, 0, [0, 2]]
    speed = (pel[:, 1:] - pel[:, :-1]).norm(dim=-1)
    torch.testing.assert_close(speed, torch.full_like(speed, 0.04), atol=5e-3, rtol=0)


def test_each_seed_is_canonical_in_its_own_frame(body):
    transl, rot, betas = initial_frames(body, 2, speed=0.05)
    cfg = RolloutConfig(num_steps=1)
    model = MotionModel(body, betas, omega=0.08, record=True)  # turns ~64 deg per segment
    Rollout(model, FakeSampler(), body, cfg).generate(transl, rot, betas, 14 * 5)
    assert len(model.seeds) == 5
    for s in model.seeds:
        j = LAYOUT.get_joints(s)
        torch.testing.assert_close(j[:, 0], torch.zeros(2, 3), atol=1e-5, rtol=0)  # pelvis at the origin
        hips = j[:, 1] - j[:, 2]
        assert (hips[:, 2].abs() < 1e-5).all() and (hips[:, 0] > 0).all()  # hips along +x
        # the walk is re-expressed: velocity stays forward-ish and of constant speed
        torch.testing.assert_close(LAYOUT.get_vels(s)[:, 0, [0, 2]].norm(dim=-1), torch.full((2,), 0.05),
                                   atol=2e-3, rtol=0)
    # first seed: velocity = J1 - J0 in the canonical frame: forward (+z) for every joint
    v0 = LAYOUT.get_vels(model.seeds[0])
    torch.testing.assert_close(v0, torch.tensor([0.0, 0.0, 0.05]).expand_as(v0), atol=1e-5, rtol=0)


def test_snap_toggle(body):
    transl, rot, betas = initial_frames(body, 2)
    out = {}
    for snap in (True, False):
        cfg = RolloutConfig(num_steps=1, snap=snap, inertialize=False)
        out[snap] = make_rollout(body, betas, cfg, lift=0.01, omega=0.02).generate(transl, rot, betas, 14 * 4 + 1)
    for k in range(4):  # each complete segment: its 15 states are output frames 14k .. 14k + 14
        low = out[True].joints[:, 14 * k: 14 * k + 15, :, 1].flatten(1).amin(1)
        torch.testing.assert_close(low, torch.full((2,), 0.01), atol=1e-5, rtol=0)
    assert out[False].joints[:, -1, :, 1].amin() > 0.4  # floats away without snapping
    # nothing else changes: horizontal motion and rotations are identical
    torch.testing.assert_close(out[True].transl[..., [0, 2]], out[False].transl[..., [0, 2]])
    torch.testing.assert_close(out[True].joints[..., [0, 2]], out[False].joints[..., [0, 2]])
    torch.testing.assert_close(out[True].rotations, out[False].rotations)


def test_inertialize_toggle(body):
    transl, rot, betas = initial_frames(body, 2)
    offset = torch.zeros(D)
    offset[LAYOUT.transl] = torch.tensor([0.05, 0.0, -0.03])
    for inert in (True, False):
        cfg = RolloutConfig(num_steps=1, inertialize=inert, snap=False)
        ro = make_rollout(body, betas, cfg, offset=offset)
        for seg in ro.segments(transl, rot, betas, 14 * 3):
            d = seg.states[:, 0] - seg.seed
            if inert:
                assert torch.equal(seg.states[:, 0], seg.seed)  # first state = seed
            else:
                torch.testing.assert_close(d[:, LAYOUT.transl], offset[LAYOUT.transl].expand(2, 3),
                                           atol=1e-5, rtol=0)


def test_reproject_toggle(body):
    transl, rot, betas = initial_frames(body, 2)
    for reproject in (True, False):
        cfg = RolloutConfig(num_steps=1, reproject=reproject, snap=False, inertialize=False)
        model = MotionModel(body, betas, joint_bias=torch.tensor([0.03, 0.0, 0.0]), record=True)
        Rollout(model, FakeSampler(), body, cfg).generate(transl, rot, betas, 14 * 3)
        for s in model.seeds[1:]:  # later seeds come from the model's state 14
            fk = LAYOUT.get_joints(pp.reproject_seed(s, body, betas))
            err = (LAYOUT.get_joints(s) - fk).norm(dim=-1)
            if reproject:
                assert err.max() < 1e-5
            else:
                torch.testing.assert_close(err, torch.full_like(err, 0.03), atol=1e-4, rtol=0)


def test_impulse_on_first_segment_only(body):
    transl, rot, betas = initial_frames(body, 3)
    lib = load_impulses(ROOT / "conf/control/impulses.yaml")
    seeds = {}
    for imp in (None, lib["left_kick"], [lib["flip_back"], None, lib["roll_forward"]]):
        cfg = RolloutConfig(num_steps=1, inertialize=False)
        model = MotionModel(body, betas, record=True)
        Rollout(model, FakeSampler(), body, cfg).generate(transl, rot, betas, 30, impulse=imp)
        seeds[str(type(imp))] = model.seeds
    base, kick, mixed = seeds[str(type(None))], seeds[str(Impulse)], seeds[str(list)]
    expect = apply_impulse(base[0], lib["left_kick"])
    torch.testing.assert_close(kick[0], expect, rtol=0, atol=0)
    expect = apply_impulse(base[0], [lib["flip_back"], None, lib["roll_forward"]])
    torch.testing.assert_close(mixed[0], expect, rtol=0, atol=0)
    # the kick's joints do not drive this fake, so later seeds are the unperturbed ones
    torch.testing.assert_close(kick[1], base[1])


def test_guidance_targets_per_segment_frame(body):
    transl, rot, betas = initial_frames(body, 2)
    v_world = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, -4.0]])
    calls = []

    def schedule(index, start):
        calls.append((index, start))
        face = torch.tensor([1.0, 0.0, 0.0]) if index < 2 else torch.tensor([0.0, 0.0, 1.0])
        return GuidanceTarget(velocity=v_world, facing=face, mode="gradient")  # the fake sampler's guidance step

    sampler = FakeSampler(guidance_step=1e-4, record=True)
    cfg = RolloutConfig(num_steps=3)
    ro = Rollout(MotionModel(body, betas, omega=0.05), sampler, body, cfg)
    segs = list(ro.segments(transl, rot, betas, 14 * 4, guidance_schedule=schedule))
    assert calls == [(0, 0), (1, 14), (2, 28), (3, 42)]
    for seg, guid in zip(segs, sampler.guidances):
        rt = seg.frame.rot.transpose(-1, -2)
        torch.testing.assert_close(guid.move_goal, (rt @ v_world[..., None])[..., 0] / 30)
        face = torch.tensor([1.0, 0.0, 0.0]) if seg.index < 2 else torch.tensor([0.0, 0.0, 1.0])
        f = (rt @ face[:, None])[..., 0]
        torch.testing.assert_close(guid.facing_goal, f / f.norm(dim=-1, keepdim=True), atol=1e-6, rtol=0)
    # a constant target works too, and guidance changes the motion
    plain = ro.generate(transl, rot, betas, 28)
    guided = ro.generate(transl, rot, betas, 28, guidance_schedule=GuidanceTarget(velocity=v_world, mode="gradient"))
    assert not torch.allclose(plain.joints, guided.joints)


def test_nan_error_names_sequence_and_segment(body):
    transl, rot, betas = initial_frames(body, 3)
    model = NanModel(body, betas, seq=1, segment=2, steps=2)
    ro = Rollout(model, FakeSampler(), body, RolloutConfig(num_steps=2))
    with pytest.raises(RolloutError, match=r"sequence 1 at segment 2"):
        ro.generate(transl, rot, betas, 100)


class RunawayModel(MotionModel):
    """A diverging model: from segment ``segment`` on, sequence ``seq`` is thrown ``jump`` m away
    (``jump=None``: its body is rolled on its side, so the hips stand vertically)."""

    def __init__(self, *a, seq=1, segment=2, steps=2, jump=None, **k):
        super().__init__(*a, **k)
        self.seq, self.segment, self.steps, self.jump, self.calls = seq, segment, steps, jump, 0

    def __call__(self, x_t, t, seed):
        x = super().__call__(x_t, t, seed)
        if self.calls // self.steps >= self.segment - 1:
            if self.jump is not None:
                x[self.seq, :, LAYOUT.transl] += torch.tensor([self.jump, 0.0, 0.0])
            else:  # the body on its side: a root rotation that puts the left hip right above the right one
                rest = self.body.rest_joints(self.betas[self.seq:self.seq + 1])[0]
                a = rest[1] - rest[2]
                axis = torch.linalg.cross(a, torch.tensor([0.0, 1.0, 0.0]))
                angle = torch.acos(a[1] / a.norm())
                rot = sixd_to_mat(LAYOUT.get_rot6d(x[self.seq]))
                rot[:, 0] = aa_to_mat(axis / axis.norm() * angle)
                x[self.seq, :, LAYOUT.rot6d] = mat_to_6d(rot).flatten(1)
        self.calls += 1
        return x


@pytest.mark.parametrize("jump", [1e6, None])
def test_divergence_error_names_sequence_and_segment(body, jump):
    """A runaway motion (pelvis 1000 km away, or hips stacked vertically) has no canonical frame:
    a clear RolloutError names the sequence and segment instead of a wrong guidance error later."""
    transl, rot, betas = initial_frames(body, 3)
    model = RunawayModel(body, betas, seq=1, segment=2, steps=2, jump=jump)
    ro = Rollout(model, FakeSampler(), body, RolloutConfig(num_steps=2, snap=False, inertialize=False))
    with pytest.raises(RolloutError, match=r"diverged in sequence 1 at segment 2 .*affected sequences: \[1\]"):
        ro.generate(transl, rot, betas, 100)


@pytest.mark.slow
def test_long_rollout_memory_is_bounded(body):
    transl, rot, betas = initial_frames(body, 1)
    ro = Rollout(GlideModel(), FakeSampler(), body, RolloutConfig(num_steps=1))
    it = ro.segments(transl, rot, betas, 10_000)
    n = 0

    def live_tensors():
        gc.collect()
        return sum(1 for o in gc.get_objects() if issubclass(type(o), torch.Tensor))

    for _ in range(30):
        next(it)
        n += 1
    tensors0 = live_tensors()
    tracemalloc.start()
    base, _ = tracemalloc.get_traced_memory()
    total = 0
    for seg in it:
        total += seg.num_frames
        n += 1
    cur, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert 30 * 14 + total == 10_000 and n == math.ceil(10_000 / 14)
    assert live_tensors() <= tensors0 + 2
    assert cur - base < 200_000 and peak - base < 2_000_000  # bytes of Python objects


def test_iterating_segments_leaves_gradients_on_in_the_caller(body):
    """The rollout runs without autograd, but a suspended or dropped segment generator must not
    switch gradients off for its caller."""
    transl, rot, betas = initial_frames(body, 2)
    ro = make_rollout(body, betas)
    segments = ro.segments(transl, rot, betas, 3 * ro.frames_per_segment)
    next(segments)
    assert torch.is_grad_enabled()
    del segments
    assert torch.is_grad_enabled()


def test_load_generator_rejects_unknown_settings_before_loading(tmp_path):
    from primal.rollout.factory import load_generator

    missing = str(tmp_path / "no.ckpt")
    with pytest.raises(ValueError, match="unknown rollout settings \\['snapp'\\]"):
        load_generator(missing, snapp=False)
    with pytest.raises(ValueError, match="spacing"):
        load_generator(missing, spacing="uniform")
    with pytest.raises(TypeError):
        load_generator(missing, "cpu", 10)  # K travels inside SamplerSettings (or num_steps=10)
