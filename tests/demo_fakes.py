"""A tiny, fast rollout and initial states for the demo tests (random weights: timing, not realism)."""
from __future__ import annotations

import math

import torch

from primal.body.models import MannequinBody
from primal.body.rotations import aa_to_mat, yaw_matrix
from primal.diffusion.sampler import DDPMSampler
from primal.diffusion.schedule import NoiseSchedule
from primal.models.factory import build_denoiser
from primal.motion import canonical as cn
from primal.rollout.generator import Rollout, RolloutConfig

T = 10  # diffusion steps of the tiny model


def tiny_rollout(num_steps: int = 2, seed: int = 0) -> Rollout:
    """A 1-layer InContext denoiser (d_model 32) with random weights and the real DDPM sampler."""
    torch.manual_seed(seed)
    model = build_denoiser(kind="incontext", d_model=32, depth=1, heads=2, ff=64, dropout=0.0,
                           num_timesteps=T).eval()
    return Rollout(model, DDPMSampler(NoiseSchedule(T)), MannequinBody(), RolloutConfig(num_steps=num_steps))


def standing_init(body, seed: int = 0, speed: float = 1.0):
    """Initial state of one body walking forward at ``speed`` m/s: (transl (1, 2, 3), rotmats, betas (1, 10))."""
    g = torch.Generator().manual_seed(seed)
    betas = torch.randn(1, 10, generator=g) * 0.5
    root = yaw_matrix(torch.rand(1, generator=g) * 2 * math.pi)
    rot = torch.cat([root[:, None], aa_to_mat(0.1 * torch.randn(1, 21, 3, generator=g))], 1)
    t0 = torch.tensor([[0.0, 0.9, 0.0]])
    fwd = cn.canonical_frame(body.joints_from_rotmats(betas, t0, rot)).rot[:, :, 2]
    return torch.stack([t0, t0 + speed * fwd / 30.0], 1), torch.stack([rot, rot], 1), betas


def init_fn(body):
    """``epoch -> initial state`` (a new random body per reset)."""
    return lambda epoch: standing_init(body, seed=epoch)


def free_port() -> int:
    """A free loopback TCP port."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
