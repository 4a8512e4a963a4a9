"""Noise schedule of the x0-predicting DDPM (docs/diffusion.md).

Symbols (Ho et al. 2020, "DDPM"; Nichol & Dhariwal 2021 for the cosine schedule):
  T           number of diffusion steps (50); t in {0, ..., T-1} indexes them, t = -1 is "clean".
  beta_t      variance of step t;  alpha_t = 1 - beta_t;  abar_t = prod_{s <= t} alpha_s  (abar_{-1} = 1).
  q(x_t | x0)            = N(sqrt(abar_t) x0, (1 - abar_t) I)                                    (DDPM eq. 4)
  q(x_{t-1} | x_t, x0)   = N(c0_t x0 + ct_t x_t, beta~_t I),                                     (DDPM eq. 6-7)
      c0_t = sqrt(abar_{t-1}) beta_t / (1 - abar_t),   ct_t = sqrt(alpha_t) (1 - abar_{t-1}) / (1 - abar_t),
      beta~_t = beta_t (1 - abar_{t-1}) / (1 - abar_t)   ("fixed small" variance; beta~_0 = 0).
  Strided steps t -> s (s < t) use the same formulas with alpha_{t|s} = abar_t / abar_s and
  beta_{t|s} = 1 - alpha_{t|s} in place of alpha_t and beta_t (``posterior(t, s)``).

Cosine schedule ("squaredcos_cap_v2", GLIDE / improved DDPM eq. 17):
  f(u) = cos(((u + s) / (1 + s)) * pi / 2)^2,   beta_t = min(1 - f((t+1)/T) / f(t/T), max_beta),
with s = 0.008 and max_beta = 0.999 (the last beta hits the cap). Tables are float64 on the CPU;
``add_noise`` casts them to the input's device and dtype (cached).
"""
from __future__ import annotations

import math

import torch

SCHEDULES = ("squaredcos_cap_v2",)


def cosine_alpha_bar(u: float, s: float = 0.008) -> float:
    """f(u) of the cosine schedule, u in [0, 1] (continuous time)."""
    return math.cos((u + s) / (1.0 + s) * math.pi / 2.0) ** 2


def cosine_betas(num_timesteps: int, s: float = 0.008, max_beta: float = 0.999) -> torch.Tensor:
    """(T,) float64 betas of the capped cosine schedule."""
    f = [cosine_alpha_bar(i / num_timesteps, s) for i in range(num_timesteps + 1)]
    return torch.tensor([min(1.0 - f[i + 1] / f[i], max_beta) for i in range(num_timesteps)],
                        dtype=torch.float64)


class NoiseSchedule:
    """betas, abar and the posterior coefficients for T steps; ``add_noise`` samples q(x_t | x0)."""

    def __init__(self, num_timesteps: int = 50, beta_schedule: str = "squaredcos_cap_v2",
                 s: float = 0.008, max_beta: float = 0.999):
        if beta_schedule not in SCHEDULES:
            raise ValueError(f"unknown beta_schedule {beta_schedule!r}; expected one of {SCHEDULES}")
        if num_timesteps < 1:
            raise ValueError(f"num_timesteps must be >= 1, got {num_timesteps}")
        self.num_timesteps = num_timesteps
        self.beta_schedule = beta_schedule

        # all (T,) float64
        self.betas = cosine_betas(num_timesteps, s, max_beta)
        self.alphas = 1.0 - self.betas
        self.alphas_cumprod = torch.cumprod(self.alphas, dim=0)  # abar_t
        self.alphas_cumprod_prev = torch.cat([torch.ones(1, dtype=torch.float64),
                                              self.alphas_cumprod[:-1]])  # abar_{t-1}, abar_{-1} = 1
        self.sqrt_alphas_cumprod = self.alphas_cumprod.sqrt()
        self.sqrt_one_minus_alphas_cumprod = (1.0 - self.alphas_cumprod).sqrt()
        # q(x_{t-1} | x_t, x0), DDPM eq. 7
        one_minus = 1.0 - self.alphas_cumprod
        self.posterior_variance = self.betas * (1.0 - self.alphas_cumprod_prev) / one_minus  # beta~_t
        self.posterior_mean_coef1 = self.betas * self.alphas_cumprod_prev.sqrt() / one_minus  # c0_t (x0)
        self.posterior_mean_coef2 = (1.0 - self.alphas_cumprod_prev) * self.alphas.sqrt() / one_minus  # ct_t
        self._cache: dict[tuple, tuple[torch.Tensor, torch.Tensor]] = {}

    def __len__(self) -> int:
        return self.num_timesteps

    def alpha_bar(self, t: int) -> float:
        """abar_t as a float; abar_{t} = 1 for t < 0 (the clean end of the chain)."""
        t = int(t)
        if t >= self.num_timesteps:
            raise ValueError(f"timestep {t} out of range [0, {self.num_timesteps})")
        return 1.0 if t < 0 else float(self.alphas_cumprod[t])

    def posterior(self, t: int, t_prev: int) -> tuple[float, float, float]:
        """(c_x0, c_xt, variance) of q(x_{t_prev} | x_t, x0) for any t_prev < t (t_prev < 0: clean).

        abar = abar_t, abar' = abar_{t_prev}, alpha = abar / abar', beta = 1 - alpha:
          mean = sqrt(abar') beta / (1 - abar) x0 + sqrt(alpha) (1 - abar') / (1 - abar) x_t,
          var  = beta (1 - abar') / (1 - abar).
        With t_prev = t - 1 these are posterior_mean_coef1/2[t] and posterior_variance[t].
        """
        t, t_prev = int(t), int(t_prev)
        if not 0 <= t < self.num_timesteps:
            raise ValueError(f"timestep {t} out of range [0, {self.num_timesteps})")
        if t_prev >= t:
            raise ValueError(f"t_prev must be < t, got t={t}, t_prev={t_prev}")
        abar, abar_p = self.alpha_bar(t), self.alpha_bar(t_prev)
        alpha = abar / abar_p
        beta = 1.0 - alpha
        c_x0 = math.sqrt(abar_p) * beta / (1.0 - abar)
        c_xt = math.sqrt(alpha) * (1.0 - abar_p) / (1.0 - abar)
        var = max(beta * (1.0 - abar_p) / (1.0 - abar), 0.0)
        return c_x0, c_xt, var

    def _noise_coefs(self, device: torch.device, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
        key = (device, dtype)
        if key not in self._cache:
            self._cache[key] = (self.sqrt_alphas_cumprod.to(device=device, dtype=dtype),
                                self.sqrt_one_minus_alphas_cumprod.to(device=device, dtype=dtype))
        return self._cache[key]

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor | int) -> torch.Tensor:
        """x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) noise  (DDPM eq. 4).

        x0, noise (B, ...); t an int or a (B,) long tensor of timesteps in [0, T).
        """
        a, b = self._noise_coefs(x0.device, x0.dtype)
        t = torch.as_tensor(t, device=x0.device, dtype=torch.long)
        shape = (-1,) + (1,) * (x0.dim() - 1) if t.dim() == 1 else ()
        return a[t].reshape(shape) * x0 + b[t].reshape(shape) * noise
