"""Movement guidance (CBG, docs/control.md) steers a trained model: with the same seed, the generated mean
horizontal velocity gets closer to a speed/direction goal than without guidance.

The model is small and trained here for a few hundred steps on synthetic walkers (random speed,
slow turns, a leg-swing gait), so it has learned that bodies keep moving; guidance then has to
change where they move. Goals: 1.5 m/s towards 0, 90, 180 and 270 degrees (the paper's CBG
directions), built by the CLI's ``goal`` semantics (movement only, no facing term).
"""
from __future__ import annotations

import time

import numpy as np
import pytest
import torch
from torch.utils.data import default_collate

from primal.body.models import MannequinBody
from primal.body.rotations import aa_to_mat, mat_to_aa, yaw_matrix
from primal.rollout.goals import guidance_schedule, yaw_direction
from primal.data.dataset import WindowDataset, canonical_batch
from primal.data.store import MotionStore, SequenceRecord, write_split
from primal.diffusion.sampler import DDPMSampler
from primal.diffusion.schedule import NoiseSchedule
from primal.models.factory import build_denoiser
from primal.rollout.generator import Rollout, RolloutConfig
from primal.train.losses import diffusion_losses

pytestmark = pytest.mark.slow
SPEED = 1.5
DIRECTIONS = (0.0, 90.0, 180.0, 270.0)
STEPS, BATCH, LR = 200, 32, 2e-3
FRAMES, FROM = 90, 30  # generate 3 s, measure from frame 30 on (as the CBG protocol, docs/evaluation.md)


def walker(body, rng: np.random.Generator, frames: int = 90) -> SequenceRecord:
    """A body walking along its facing at a random speed (0.2-2 m/s), turning slowly, feet on y = 0."""
    t = np.arange(frames) / 30.0
    speed, omega, th0 = rng.uniform(0.2, 2.0), rng.uniform(-0.6, 0.6), rng.uniform(0, 2 * np.pi)
    th = th0 + omega * t
    fwd = np.stack([np.sin(th), np.zeros_like(th), np.cos(th)], -1)
    transl = np.cumsum(speed * fwd / 30.0, 0)
    phase, amp = 2 * np.pi * (0.8 + 0.6 * speed) * t, 0.2 + 0.2 * speed
    pose = np.zeros((frames, 22, 3))
    pose[:, 0] = mat_to_aa(yaw_matrix(torch.from_numpy(th))).numpy()
    pose[:, 1, 0], pose[:, 2, 0] = amp * np.sin(phase), -amp * np.sin(phase)  # hips swing
    pose[:, 4, 0], pose[:, 5, 0] = 0.3 * amp * (1 + np.sin(phase + 1)), 0.3 * amp * (1 - np.sin(phase + 1))
    pose[:, 16, 2], pose[:, 17, 2] = -1.2, 1.2  # arms down
    betas = np.zeros(16)
    betas[:10] = rng.normal(0, 0.5, 10)
    f = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
    with torch.no_grad():
        joints = body.joints(f(betas[:10]), f(transl), f(pose[:, 0]), f(pose[:, 1:])).numpy()
    lift = -joints[..., 1].min()
    transl[:, 1] += lift
    joints[..., 1] += lift
    return SequenceRecord("W/walker/walk", "CMU", transl.astype(np.float32), pose.astype(np.float32),
                          joints, betas.astype(np.float32), 30.0)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    torch.manual_seed(0)
    body = MannequinBody()
    root = tmp_path_factory.mktemp("guidance")
    rng = np.random.default_rng(0)
    write_split(root / "train", [walker(body, rng) for _ in range(8)])
    write_split(root / "test", [walker(body, rng) for _ in range(4)])
    ds = WindowDataset(MotionStore(root / "train"), 15, seed=0)
    x0_all, betas_all = canonical_batch(default_collate([ds[i] for i in range(len(ds))]), body)  # (W, 15, 267)

    model = build_denoiser(d_model=64, depth=2, heads=4, ff=256, dropout=0.0)
    schedule = NoiseSchedule(50)
    opt = torch.optim.AdamW(model.parameters(), lr=LR)
    g = torch.Generator().manual_seed(0)
    t0 = time.perf_counter()
    for _ in range(STEPS):
        idx = torch.randint(0, len(x0_all), (BATCH,), generator=g)
        x0, betas = x0_all[idx], betas_all[idx]
        t = torch.randint(0, 50, (BATCH,), generator=g)
        x_t = schedule.add_noise(x0, torch.randn(x0.shape, generator=g), t)
        loss = diffusion_losses(model(x_t, t, x0[:, 0]), x0, betas, body)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    print(f"trained {STEPS} steps in {time.perf_counter() - t0:.1f} s, final loss {loss.item():.4f}")
    model.eval()

    store = MotionStore(root / "test")
    seqs = [store.sequence(i) for i in range(len(store))]
    init_transl = torch.stack([torch.from_numpy(np.array(s["transl"][:2])) for s in seqs])
    init_rot = torch.stack([aa_to_mat(torch.from_numpy(np.array(s["pose"][:2]))) for s in seqs])
    betas = torch.stack([torch.from_numpy(np.array(s["betas"][:10])) for s in seqs])
    rollout = Rollout(model, DDPMSampler(schedule), body, RolloutConfig(num_steps=10))
    return rollout, init_transl, init_rot, betas


def mean_velocity(setup, schedule) -> torch.Tensor:
    """Mean horizontal pelvis velocity (B, 2) in m/s (x, z) from frame FROM on, seed 0."""
    rollout, init_transl, init_rot, betas = setup
    res = rollout.generate(init_transl, init_rot, betas, FRAMES, generator=torch.Generator().manual_seed(0),
                           guidance_schedule=schedule)
    pelvis = res.joints[:, :, 0]  # (B, F, 3)
    v = (pelvis[:, FROM:] - pelvis[:, FROM - 1:-1]).mean(1) * 30.0
    return v[:, [0, 2]]


def test_movement_guidance_moves_mean_velocity_toward_goal(setup):
    free = mean_velocity(setup, None)
    errors, gains = [], []
    for d in DIRECTIONS:
        sched = guidance_schedule({"speed": SPEED, "direction": d, "face_movement": False, "mode": "gradient"},
                                  heading_deg=0.0)
        goal = (SPEED * yaw_direction(d))[[0, 2]]
        guided = mean_velocity(setup, sched)
        unit = goal / SPEED
        e_free, e_guided = (free - goal).norm(dim=-1).mean(), (guided - goal).norm(dim=-1).mean()
        gain = ((guided - free) @ unit).mean()  # m/s gained along the goal direction
        print(f"{d:5.0f} deg: error {e_free:.3f} -> {e_guided:.3f} m/s, along goal {gain:+.3f} m/s")
        errors.append((float(e_free), float(e_guided)))
        gains.append(float(gain))
    e_free = np.mean([e[0] for e in errors])
    e_guided = np.mean([e[1] for e in errors])
    assert e_guided < 0.9 * e_free, (e_free, e_guided)  # measurably closer to the goal on average
    assert np.mean(gains) > 0.15, gains                   # and faster along the goal direction
    assert sum(g > 0 for g in gains) >= 3, gains           # in (nearly) every direction


def test_no_goal_is_exactly_unguided(setup):
    """Guidance off (all goal fields null) is bit-identical to no schedule at all."""
    assert guidance_schedule({"speed": None, "direction": None}, 0.0) is None
    sched = guidance_schedule({"speed": SPEED, "direction": 0.0, "w_move": 0.0, "face_movement": False,
                               "mode": "gradient"}, 0.0)
    torch.testing.assert_close(mean_velocity(setup, sched), mean_velocity(setup, None))


def facing_after(setup, target) -> torch.Tensor:
    """World facing yaw (B,) in degrees of the last frame, seed 0, with a guidance target."""
    from primal.eval.metrics import facing_directions

    rollout, init_transl, init_rot, betas = setup
    res = rollout.generate(init_transl, init_rot, betas, FRAMES, generator=torch.Generator().manual_seed(0),
                           guidance_schedule=target)
    z = facing_directions(res.joints[:, -1:].double())[:, 0]  # (B, 2) x, z
    return torch.rad2deg(torch.atan2(z[:, 0], z[:, 1]))


@pytest.mark.parametrize("turn", [90.0, -90.0])
def test_projection_facing_guidance_turns_the_body_towards_goals_on_both_sides(setup, turn):
    """Facing-only projection guidance (CBG mode "projection"): after 3 s the body faces within 30 deg
    of a goal 90 deg to its left or right, where the unguided body is about 90 deg away."""
    from primal.rollout.guidance import GuidanceTarget

    free = facing_after(setup, None)
    goal = free + turn  # per sequence, relative to where it would face unguided
    rad = torch.deg2rad(goal)
    facing = torch.stack([torch.sin(rad), torch.zeros_like(rad), torch.cos(rad)], -1)
    guided = facing_after(setup, GuidanceTarget(facing=facing, mode="projection"))
    err = lambda a: (torch.remainder(a - goal + 180, 360) - 180).abs()  # noqa: E731
    print(f"turn {turn:+.0f}: facing error {err(free).mean():.1f} -> {err(guided).mean():.1f} deg")
    assert err(free).mean() > 60
    assert err(guided).max() < 30, err(guided)


@pytest.mark.parametrize("speed", [1.0, 3.0])
def test_projection_speed_guidance_moves_mean_speed_towards_the_goal(setup, speed):
    """Speed guidance along the initial facing halves the distance to a 1 or 3 m/s goal."""
    from primal.rollout.guidance import GuidanceTarget

    free = mean_velocity(setup, None).norm(dim=-1)
    rollout, init_transl, init_rot, betas = setup
    direction = torch.nn.functional.normalize(mean_velocity(setup, None), dim=-1)  # (B, 2) current heading
    vel = torch.stack([direction[:, 0], torch.zeros(len(direction)), direction[:, 1]], -1) * speed
    guided = mean_velocity(setup, GuidanceTarget(velocity=vel, mode="projection")).norm(dim=-1)
    print(f"goal {speed} m/s: mean speed {free.mean():.2f} -> {guided.mean():.2f} m/s")
    assert (guided - speed).abs().mean() < 0.5 * (free - speed).abs().mean()


def test_a_trained_rollout_keeps_walking_for_240_frames(setup):
    """Unguided, from walking states, the pelvis still moves at 0.2 m/s or more over the last 2 s."""
    rollout, init_transl, init_rot, betas = setup
    res = rollout.generate(init_transl, init_rot, betas, 240, generator=torch.Generator().manual_seed(0))
    pelvis = res.joints[:, :, 0][..., [0, 2]]
    speed = ((pelvis[:, 181:] - pelvis[:, 180:-1]).norm(dim=-1) * 30).mean(1)
    print("speed over 6-8 s:", speed.numpy().round(2))
    assert (speed > 0.2).all(), speed
