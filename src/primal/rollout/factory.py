"""Checkpoint -> ready-to-run motion generator: the one entry point for CLI, protocols, benchmarks."""
from __future__ import annotations

from dataclasses import replace

import torch

from primal.diffusion.sampler import DDPMSampler
from primal.diffusion.schedule import NoiseSchedule
from primal.rollout.generator import Rollout, RolloutConfig


def load_generator(checkpoint: str, device: str = "cpu", num_steps: int | None = None, ema: bool = True,
                   spacing: str = "trailing", **rollout_overrides) -> Rollout:
    """A :class:`Rollout` over a trained checkpoint (EMA weights by default).

    ``rollout_overrides`` set :class:`RolloutConfig` fields (``snap=False``, ...). The rollout needs
    ``required_frames`` (= 2) initial world frames per sequence.
    """
    from primal.train.module import MotorModule

    module = MotorModule.load_from_checkpoint(checkpoint, map_location=device)
    model = module.denoiser(ema).to(device)
    train = module.hparams["train"]
    cfg = RolloutConfig(num_steps=num_steps or train.get("num_timesteps", 50),
                        vel_scale=train.get("vel_scale", 1.0))
    cfg = replace(cfg, **rollout_overrides)
    sampler = DDPMSampler(NoiseSchedule(train.get("num_timesteps", 50)), spacing=spacing)
    rollout = Rollout(model, sampler, module.body.to(device), cfg)
    rollout.checkpoint = checkpoint
    return rollout


def torch_device(name: str) -> torch.device:
    """Validate a device name from the config (clear error when CUDA is asked for but absent)."""
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise RuntimeError(f"device={name} asked for, but torch sees no CUDA device; use device=cpu")
    return torch.device(name)
