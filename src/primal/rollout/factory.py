"""Checkpoint -> ready-to-run motion generator: the one entry point for CLI, protocols, benchmarks."""
from __future__ import annotations

import warnings
from dataclasses import replace

import torch

from primal.rollout.generator import Rollout, RolloutConfig


def load_generator(checkpoint: str, device: str = "cpu", num_steps: int | None = None, ema: bool = True,
                   spacing: str = "trailing", temperature: float = 1.0, temperature_from_t: int = 0,
                   **rollout_overrides) -> Rollout:
    """A :class:`Rollout` over a trained checkpoint (EMA weights by default) of any model kind.

    ``rollout_overrides`` set :class:`RolloutConfig` fields (``snap=False``, ...). The rollout needs
    ``generator.required_frames`` initial world frames per sequence: 2 for PRIMAL's models,
    history + 1 for the baselines (docs/models.md#baselines). ``num_steps`` defaults to the model's T; the
    baselines are defined by their own short chains (T = 10), so a larger ``num_steps`` (e.g. the
    50 steps of PRIMAL's evaluation) is capped at their T with a warning. ``temperature`` (1: the
    DDPM posterior) scales the sampler's noise on steps t >= ``temperature_from_t`` (a diagnostic;
    :class:`primal.diffusion.sampler.DDPMSampler`).
    """
    from primal.models.checkpoint import load_trained

    trained = load_trained(checkpoint, ema=ema, device=device)
    train = trained.hparams["train"]
    T = trained.num_timesteps
    steps = num_steps or T
    kind = trained.kind.name
    if trained.kind.baseline and steps > T:
        warnings.warn(f"{checkpoint}: the {kind} baseline samples at most its {T} trained steps; "
                      f"num_steps={steps} capped at {T}", stacklevel=2)
        steps = T
    cfg = RolloutConfig(num_steps=steps, vel_scale=train.get("vel_scale", 1.0))
    cfg = replace(cfg, **rollout_overrides)
    rollout = Rollout(trained.network, trained.sampler(spacing, temperature, temperature_from_t), trained.body, cfg)
    rollout.checkpoint = checkpoint
    rollout.kind = kind
    return rollout


def torch_device(name: str) -> torch.device:
    """Validate a device name from the config (clear error when CUDA is asked for but absent)."""
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise RuntimeError(f"device={name} asked for, but torch sees no CUDA device; use device=cpu")
    return torch.device(name)
