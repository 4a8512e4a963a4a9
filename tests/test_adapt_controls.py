"""Adaptor controls (docs/adaptation.md): target rescaling, world targets per segment, action schedules."""
from __future__ import annotations

import math

import pytest
import torch

from primal.body.models import MannequinBody
from primal.body.rotations import mat_to_6d, sixd_to_mat, yaw_matrix
from primal.models.adapt import TargetControl, rescale_target
from primal.models.adapt.conditioners import ActionConditioner, TargetConditioner, parse_schedule, target_in_frame
from primal.motion import canonical as cn
from primal.motion.layout import LAYOUT
from primal.rollout.generator import Rollout, RolloutConfig

N = 15
LABELS = ["jump", "kick", "punch", "run", "walk"]


def test_rescale_at_zero_is_finite_with_gradient():
    x = torch.zeros(3, 2, requires_grad=True)
    g = rescale_target(x)
    assert torch.equal(g, torch.zeros(3, 2))
    g.sum().backward()
    assert torch.isfinite(x.grad).all()
    torch.testing.assert_close(x.grad, torch.full((3, 2), 2.0))  # g(x) ~ 2x near 0
    tiny = torch.tensor([[1e-9, -2e-9]])
    torch.testing.assert_close(rescale_target(tiny), 2 * tiny)


def test_rescale_formula_and_large_distances():
    x = torch.tensor([[3.0, 4.0], [0.3, -0.4], [-1e4, 1e4], [1e30, 0.0]])
    g = rescale_target(x)
    r = torch.hypot(x[:, :1], x[:, 1:])  # (x.norm overflows at 1e30 in float32)
    torch.testing.assert_close(g[:2], (2 * (1 - torch.exp(-r)) * x / r)[:2])
    assert torch.isfinite(g).all()
    torch.testing.assert_close(g[2:].norm(dim=-1), torch.full((2,), 2.0))  # length -> 2
    torch.testing.assert_close(g[2:] / 2, x[2:] / r[2:])  # direction kept
    assert TargetControl(8)(x).shape == (4, 8)


def test_target_in_frame_rotates_and_translates():
    frame = cn.Frame(rot=yaw_matrix(torch.tensor([math.pi / 2])), origin=torch.tensor([[1.0, 0.9, 2.0]]))
    world = torch.tensor([1.0, 2.0]) + 2.0 * frame.rot[0, [0, 2], 2]  # 2 m along the frame's forward
    torch.testing.assert_close(target_in_frame(world, frame), torch.tensor([[0.0, 2.0]]), atol=1e-6, rtol=0)


class TurnThenStand:
    """Fake adaptor: the seed's body turns on the spot by ``angle`` over segment 0, then stands;
    records the control y of every call."""

    horizon, dim_state = N, LAYOUT.dim

    def __init__(self, body, betas, angle, steps):
        self.body, self.betas, self.angle, self.steps = body, betas, angle, steps
        self.calls, self.ys = 0, []

    def __call__(self, x_t, t, seed, y=None, w=1.0):
        if self.calls % self.steps == 0:
            self.ys.append(None if y is None else y.clone())
        omega = self.angle / (N - 1) if self.calls < self.steps else 0.0
        self.calls += 1
        b = seed.shape[0]
        rot0 = sixd_to_mat(LAYOUT.get_rot6d(seed))
        root = yaw_matrix(torch.arange(N + 1.0) * omega)[None] @ rot0[:, None, 0]
        rot = torch.cat([root[:, :, None], rot0[:, None, 1:].expand(b, N + 1, 21, 3, 3)], 2)
        transl = LAYOUT.get_transl(seed)[:, None].expand(b, N + 1, 3)
        joints = self.body.joints_from_rotmats(self.betas[:, None], transl, rot)
        return LAYOUT.pack(transl[:, :N], mat_to_6d(rot[:, :N]), joints[:, :N], joints[:, 1:] - joints[:, :-1])


class KSampler:
    def sample(self, model, seed, num_steps, generator=None, guidance=None):
        x = torch.zeros(seed.shape[0], model.horizon, seed.shape[-1])
        for k in reversed(range(num_steps)):
            x = model(x, torch.full((seed.shape[0],), k), seed)
        return x


def standing(body, b=2):
    g = torch.Generator().manual_seed(0)
    betas = torch.randn(b, 10, generator=g)
    rot = torch.eye(3).expand(b, 22, 3, 3).clone()
    rot[:, 0] = yaw_matrix(torch.rand(b, generator=g) * 2 * math.pi)
    transl = torch.tensor([[0.5, 0.3, -1.0]]).expand(b, 3)
    return transl[:, None].repeat(1, 2, 1), rot[:, None].repeat(1, 2, 1, 1, 1), betas


def test_world_target_straight_ahead_stays_straight_ahead_after_a_turn():
    body = MannequinBody()
    transl, rot, betas = standing(body)
    steps = 2
    cfg = RolloutConfig(num_steps=steps)
    # where the body faces after its 90 degree turn, from an uncontrolled run
    fake = TurnThenStand(body, betas, math.pi / 2, steps)
    after = list(Rollout(fake, KSampler(), body, cfg).segments(transl, rot, betas, 14 * 4))[1].frame
    target = after.origin[:, [0, 2]] + 2.0 * after.rot[:, [0, 2], 2]  # 2 m straight ahead after the turn

    fake = TurnThenStand(body, betas, math.pi / 2, steps)
    ro = Rollout(fake, KSampler(), body, cfg)
    segs = list(ro.segments(transl, rot, betas, 14 * 4, conditioner=TargetConditioner(fake, target)))
    assert len(fake.ys) == len(segs) == 4
    before = fake.ys[0]  # before the turn the target is 2 m to the side
    torch.testing.assert_close(before.abs(), torch.tensor([[2.0, 0.0]] * 2), atol=1e-4, rtol=0)
    for y in fake.ys[1:]:  # after it: straight ahead, in every later segment's own frame
        torch.testing.assert_close(y, torch.tensor([[0.0, 2.0]] * 2), atol=1e-4, rtol=0)
    for seg, y in zip(segs, fake.ys):
        torch.testing.assert_close(y, target_in_frame(target, seg.frame))


def test_action_schedule_per_segment():
    cond = ActionConditioner(None, [{"frame": 90, "action": "punch"}, {"frame": 0, "action": "walk"}], LABELS)
    assert [cond.label_at(f) for f in (0, 89, 90, 500)] == [4, 4, 2, 2]
    frame = cn.Frame(rot=torch.eye(3)[None], origin=torch.zeros(1, 3))
    assert [int(cond(None, frame, i).y) for i in (0, 6, 7)] == [4, 4, 2]  # segment 7 starts at frame 98
    assert parse_schedule("kick", LABELS) == [(0, 1)]
    with pytest.raises(ValueError, match="unknown action 'dance'"):
        parse_schedule("dance", LABELS)
    with pytest.raises(ValueError, match="start at frame 0"):
        parse_schedule([{"frame": 10, "action": "kick"}], LABELS)
