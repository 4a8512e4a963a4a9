"""Ancestral DDPM sampling for an x0-predicting denoiser, with strided steps (docs/diffusion.md#sampling).

A K-step chain visits timesteps t_0 > t_1 > ... > t_{K-1} >= 0 and then the clean end t_K = -1.
Each step draws x_{t_{i+1}} ~ q(x_{t_{i+1}} | x_{t_i}, x0_hat) (``NoiseSchedule.posterior``); the
last step (t_prev < 0) has zero variance and returns x0_hat itself.

Timestep spacings (Lin et al. 2024, "Common Diffusion Noise Schedules and Sample Steps are Flawed",
Table 2), for T = 50:
  trailing (default)  t_i = round(T (K - i) / K) - 1: always starts at T-1. K=10 -> 49, 44, ..., 4.
  linspace            t_i = round((T-1) (1 - i / (K-1))): starts at T-1, ends at 0 (K=1 -> [T-1]).
  leading             t_i = (K-1-i) floor(T / K): the released code's default, kept only to
                      reproduce it. It starts at (K-1) floor(T/K) < T-1 for every K < T, e.g.
                      K=1 -> [0], K=7 -> 42, K=10 -> 45, and t = K-1 for 25 < K < 50, so the chain
                      never sees the noise level it is initialised with. Do not use it.

The knobs (K, spacing, temperature) and their defaults: :class:`primal.diffusion.settings.SamplerSettings`.

Temperature (a diagnostic, 1 by default): ``temperature`` multiplies the noise drawn on the steps
with t >= ``temperature_from_t``; the posterior mean, and the sigma that scales guidance, stay as
they are. Above 1 on the early (noisy) steps, where a segment's branch is chosen (stay or start
walking), it brings back branches that a smooth learned denoiser hedges over
(docs/diffusion.md#why-rollouts-stop-the-missing-start-mode), at a cost in jitter.

Guidance (docs/control.md): ``guidance(x0_hat, t)`` returns g (shaped like x0_hat, the negative loss
gradient) or None; ``step`` adds sigma * g to the posterior mean, where sigma is that step's
posterior std. It is only called for steps with t_prev >= 0 (sigma > 0; always t > 0). A guidance
with a ``correct(x0_hat, t) -> x0_hat`` method (x0-space guidance) instead corrects the estimate
before every step, and after the last one too when its ``final`` is true.

A model with a ``normalizer`` (:mod:`primal.motion.normalization`) is sampled on z = (x - mean) / std:
its condition is normalised, each x0_hat is mapped back to raw states for guidance (a gradient g
becomes std * g in z) and the result is returned in raw states.
"""
from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Callable, Optional

import numpy as np
import torch

from primal.diffusion.schedule import NoiseSchedule
from primal.diffusion.settings import SPACINGS, SamplerSettings
from primal.motion.normalization import normalizer_of

__all__ = ["SPACINGS", "DDPMSampler", "Guidance", "SamplerSettings", "StepOutput", "make_timesteps", "randn"]

Guidance = Callable[[torch.Tensor, int], Optional[torch.Tensor]]


@dataclass
class StepOutput:
    """One reverse step t -> t_prev."""

    prev_sample: torch.Tensor  # (B, N, D) x_{t_prev} (x0_hat when t_prev < 0)
    pred_original_sample: torch.Tensor  # (B, N, D) x0_hat
    mean: torch.Tensor  # (B, N, D) posterior mean, guidance shift included
    std: float  # posterior standard deviation sigma (0 when t_prev < 0)


def make_timesteps(num_train_timesteps: int, num_steps: int, spacing: str = SamplerSettings.spacing) -> torch.Tensor:
    """(K,) long, strictly decreasing timesteps of a K-step chain (see the module docstring)."""
    T, K = num_train_timesteps, num_steps
    if not 1 <= K <= T:
        raise ValueError(f"num_steps must be in [1, {T}], got {K}")
    if spacing == "trailing":
        ts = [round(Fraction(T * (K - i), K)) - 1 for i in range(K)]  # exact rational, half-to-even
    elif spacing == "linspace":
        ts = np.linspace(T - 1, 0, K).round().astype(np.int64).tolist() if K > 1 else [T - 1]
    elif spacing == "leading":
        ratio = T // K
        ts = [(K - 1 - i) * ratio for i in range(K)]
    else:
        raise ValueError(f"unknown spacing {spacing!r}; expected one of {SPACINGS}")
    return torch.tensor(ts, dtype=torch.long)


def randn(shape: tuple[int, ...], generator: torch.Generator | None, device: torch.device,
          dtype: torch.dtype) -> torch.Tensor:
    """N(0, I) drawn on the generator's device (so a CPU generator gives the same numbers for
    every target device), then moved to ``device``."""
    if generator is None:
        return torch.randn(shape, device=device, dtype=dtype)
    return torch.randn(shape, generator=generator, device=generator.device, dtype=dtype).to(device)


class DDPMSampler:
    """diffusers-style scheduler: ``set_timesteps`` -> loop of ``step``; ``sample`` runs the loop."""

    def __init__(self, schedule: NoiseSchedule, spacing: str = SamplerSettings.spacing,
                 temperature: float = SamplerSettings.temperature,
                 temperature_from_t: int = SamplerSettings.temperature_from_t):
        SamplerSettings(spacing=spacing, temperature=temperature, temperature_from_t=temperature_from_t)  # validates
        self.schedule = schedule
        self.spacing = spacing
        self.temperature, self.temperature_from_t = float(temperature), int(temperature_from_t)
        self.set_timesteps(schedule.num_timesteps)

    @classmethod
    def from_settings(cls, schedule: NoiseSchedule, settings: SamplerSettings) -> DDPMSampler:
        """The sampler of ``settings`` (its ``num_steps`` is the caller's K: :meth:`sample` takes it)."""
        return cls(schedule, settings.spacing, settings.temperature, settings.temperature_from_t)

    @property
    def num_train_timesteps(self) -> int:
        return self.schedule.num_timesteps

    def set_timesteps(self, num_steps: int, spacing: str | None = None) -> torch.Tensor:
        """Choose the K timesteps of the chain; returns (and stores) ``self.timesteps`` (K,) long."""
        self.timesteps = make_timesteps(self.num_train_timesteps, num_steps, spacing or self.spacing)
        self.num_steps = num_steps
        return self.timesteps

    def previous_timestep(self, i: int) -> int:
        """t_{i+1} of the current chain; -1 after the last timestep."""
        return int(self.timesteps[i + 1]) if i + 1 < len(self.timesteps) else -1

    def step(self, x0_hat: torch.Tensor, t: int, t_prev: int, x_t: torch.Tensor,
             generator: torch.Generator | None = None,
             guidance_mean_shift: torch.Tensor | None = None) -> StepOutput:
        """x_{t_prev} ~ N(mu + sigma g, (tau sigma)^2 I), with (mu, sigma^2) of q(x_{t_prev} | x_t, x0_hat)
        and tau the temperature on this step (1 unless t >= ``temperature_from_t``).

        x0_hat, x_t (B, N, D); t, t_prev ints with t_prev < t (t_prev < 0: return x0_hat, no noise);
        guidance_mean_shift: g (B, N, D), scaled by sigma here (so it has no effect when sigma = 0).
        """
        t, t_prev = int(t), int(t_prev)
        if t_prev < 0:
            self.schedule.posterior(t, -1)  # validates t
            return StepOutput(prev_sample=x0_hat, pred_original_sample=x0_hat, mean=x0_hat, std=0.0)
        c_x0, c_xt, var = self.schedule.posterior(t, t_prev)
        std = var ** 0.5
        mean = c_x0 * x0_hat + c_xt * x_t  # DDPM eq. 7 (strided)
        if guidance_mean_shift is not None:
            mean = mean + std * guidance_mean_shift  # docs/control.md: shift scaled by sigma_t
        noise = randn(tuple(x_t.shape), generator, x_t.device, x_t.dtype)
        tau = self.temperature if t >= self.temperature_from_t else 1.0
        return StepOutput(prev_sample=mean + tau * std * noise, pred_original_sample=x0_hat, mean=mean, std=std)

    def sample(self, model: torch.nn.Module, seed: torch.Tensor, num_steps: int | None = None,
               generator: torch.Generator | None = None, guidance: Guidance | None = None,
               shape: tuple[int, ...] | None = None) -> torch.Tensor:
        """Run the K-step chain from x_T ~ N(0, I); returns x0 (B, N, D).

        model(x_t (B, N, D), t (B,) long, seed (B, D)) -> x0_hat (B, N, D), called under no_grad
        (put it in eval mode first: dropout would draw from the global RNG). seed (B, D) is the clean
        seed state; shape defaults to (B, model.horizon, model.dim_state). num_steps defaults to T.
        guidance(x0_hat, t) -> g or None is called outside no_grad for steps with t_prev >= 0.
        Deterministic for a given ``generator`` (the only source of randomness).
        """
        timesteps = self.set_timesteps(num_steps or self.num_train_timesteps)
        B = seed.shape[0]
        shape = tuple(shape) if shape is not None else (B, model.horizon, model.dim_state)
        if shape[0] != B:
            raise ValueError(f"shape {shape} does not match the seed batch size {B}")
        norm = normalizer_of(model)  # the chain runs on z = (x - mean) / std when the model has one
        condition = seed if norm is None else norm(seed)
        x = randn(shape, generator, seed.device, seed.dtype)  # (B, N, D) x_{T-1} ~ N(0, I)
        for i, t in enumerate(timesteps.tolist()):
            t_prev = self.previous_timestep(i)
            t_batch = torch.full((B,), t, dtype=torch.long, device=seed.device)  # (B,)
            with torch.no_grad():
                x0_hat = model(x, t_batch, condition)  # (B, N, D)
            if norm is not None:
                x0_hat = norm.inverse(x0_hat)  # guidance sees raw states
            g = None
            if hasattr(guidance, "correct"):  # x0-space guidance: correct the estimate itself
                if t_prev >= 0 or guidance.final:
                    x0_hat = guidance.correct(x0_hat, t)
            elif guidance is not None and t_prev >= 0:
                g = guidance(x0_hat, t)
            if norm is not None:
                x0_hat = norm(x0_hat)
                g = None if g is None else g * norm.std  # d/dz = std d/dx
            x = self.step(x0_hat, t, t_prev, x, generator, guidance_mean_shift=g).prev_sample
        return (x if norm is None else norm.inverse(x)).detach()
