"""Lightning modules of the baselines (docs/models.md#baselines), trained by the same pretraining stage.

They reuse :class:`primal.train.module.MotorModule` (data, canonicalization, EMA, optimiser,
per-step seeding, checkpoints) and override its hooks. A training window holds
``history + future`` canonical states (``history + future + 1`` loaded frames): the data
pipeline canonicalizes it in the frame of state 0, :func:`reframe_states` moves it into the frame
of the last history state (the rollout's seed), then it is split into history and future.

- :class:`DiPModule`: DDPM x0-prediction over the future given the history; PRIMAL's loss
  (L_simple + L_FK + L_FKV) on the future states.
- :class:`DARTModule`: the primitive VAE (PRIMAL's loss on the decoded future + ``kl_weight`` KL)
  and the latent denoiser (MSE to the stop-gradient posterior mean, x0-prediction) in one step.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from primal.models.registry import build_network, model_config
from primal.motion.states import reframe_states
from primal.train.losses import diffusion_losses
from primal.train.module import MotorModule


class BaselineModule(MotorModule):
    """Shared parts: the config and network of ``model['kind']``, windows of history + future."""

    def build_model(self, model: dict) -> torch.nn.Module:
        self.model_cfg = model_config(model)
        return build_network(self.model_cfg)  # raw states: the baselines never normalise

    @property
    def self_seeding(self) -> bool:
        return False  # the baselines train as published: on real seeds only

    @property
    def history(self) -> int:
        return self.model_cfg.history

    @property
    def window_states(self) -> int:
        return self.model_cfg.history + self.model_cfg.future

    def split(self, x0: torch.Tensor, betas: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Window (B, H+F, D) in the frame of state 0 -> history (B, H, D), future (B, F, D), both in
        the frame of state H-1."""
        if x0.shape[1] != self.window_states:
            raise ValueError(f"{self.model_cfg.kind}: expected windows of {self.window_states} states "
                             f"(history {self.history} + future {self.model_cfg.future}), got {x0.shape[1]}")
        x = reframe_states(x0, betas, self.body, self.seed_index)
        return x[:, :self.history], x[:, self.history:]


class DiPModule(BaselineModule):
    """DiP-style: x0_hat(future) = G(x_t, t, history)."""

    def losses(self, x0: torch.Tensor, betas: torch.Tensor, g: torch.Generator,
               t: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        hist, fut = self.split(x0, betas)
        t = torch.randint(0, self.cfg.num_timesteps, (fut.shape[0],), generator=g).to(self.device) if t is None else t
        noise = torch.randn(fut.shape, generator=g).to(fut)
        x0_hat = self.model(self.schedule.add_noise(fut, noise, t), t, hist)
        return diffusion_losses(x0_hat, fut, betas, self.body, self.cfg.loss, vel_scale=self.cfg.vel_scale)


class DARTModule(BaselineModule):
    """DART-style: VAE over primitives + latent diffusion on the stop-gradient posterior mean."""

    def losses(self, x0: torch.Tensor, betas: torch.Tensor, g: torch.Generator,
               t: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        cfg, net = self.model_cfg, self.model
        hist, fut = self.split(x0, betas)
        mu, logvar = net.vae.encode(hist, fut)  # (B, Lz, Dz)
        eps = torch.randn(mu.shape, generator=g).to(mu)
        fut_hat = net.vae.decode(mu + torch.exp(0.5 * logvar) * eps, hist)
        rec = diffusion_losses(fut_hat, fut, betas, self.body, self.cfg.loss, vel_scale=self.cfg.vel_scale)
        kl = 0.5 * (mu.square() + logvar.exp() - 1.0 - logvar).mean()
        # latent diffusion p(z | history), x0-prediction on the posterior mean (no gradient into the VAE)
        z0 = mu.detach()
        t = torch.randint(0, self.cfg.num_timesteps, (z0.shape[0],), generator=g).to(self.device) if t is None else t
        noise = torch.randn(z0.shape, generator=g).to(z0)
        latent = F.mse_loss(net.denoiser(self.schedule.add_noise(z0, noise, t), t, hist), z0)
        loss = rec["loss"] + cfg.kl_weight * kl + cfg.latent_weight * latent
        return {"loss": loss, "rec": rec["loss"], "simple": rec["simple"], "fk": rec["fk"], "fkv": rec["fkv"],
                "kl": kl, "latent": latent, "latent_std": z0.std()}

