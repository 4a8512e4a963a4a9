"""DART-style baseline (docs/models.md#baselines): a VAE tokenizer of motion primitives + a latent diffusion model.

DART (Zhao et al., ICLR 2025) cuts motion into primitives of H = 2 history and F = 8 future
frames, compresses each primitive's future into a small latent with a VAE conditioned on the
history, and rolls out a 10-step latent diffusion model p(z | history). Here it uses PRIMAL's
267-d state and data; every primitive (H + F states) is in the canonical frame of its last
history state (the rollout's seed), so the F decoded states are all new (``includes_seed`` False).

Primitive VAE (transformer encoder and decoder, pre-LN, SiLU, ``depth`` layers each):
  encoder  [q_1..q_Lz ; Linear(history) ; Linear(future)] + PE -> blocks -> Linear(d -> 2 Dz) at
           the Lz learned query tokens -> (mu, log sigma^2)   (B, Lz, Dz) each
  decoder  [Linear(z) ; Linear(history) ; r_1..r_F] + PE -> blocks -> Linear(d -> 267) at the F
           learned query tokens -> future states (B, F, D)
Latent denoiser (residual MLP, ``depth`` blocks of LN - Linear(d, ff) - SiLU - dropout - Linear(ff, d)):
  h = Linear(flat z_t) + Linear(flat history) + TimestepEmbedding(t);  z0_hat = Linear(LN(h)) (B, Lz, Dz)
It predicts z0 (x0-prediction), so :class:`primal.diffusion.sampler.DDPMSampler` samples it;
:class:`DARTSampler` runs that chain in latent space and decodes, behind the sampler interface the
rollout uses.

Training (``primal.train.baseline_modules.DARTModule``): VAE loss = PRIMAL's L_simple + L_FK +
L_FKV on the decoded future + ``kl_weight`` KL(q(z | history, future) || N(0, I)) (mean over
latent entries); latent diffusion loss = MSE(z0_hat, mu) on the stop-gradient posterior mean,
both in every step.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from primal.models.embeddings import SinusoidalPositionalEncoding, TimestepEmbedding


def _blocks(d_model: int, depth: int, heads: int, ff: int, dropout: float) -> nn.ModuleList:
    return nn.ModuleList([
        nn.TransformerEncoderLayer(d_model, heads, dim_feedforward=ff, dropout=dropout,
                                   activation=F.silu, batch_first=True, norm_first=True)
        for _ in range(depth)
    ])


class PrimitiveVAE(nn.Module):
    """q(z | history, future) and the decoder (history, z) -> future."""

    def __init__(self, dim_state: int = 267, d_model: int = 256, depth: int = 4, heads: int = 8,
                 ff: int = 1024, dropout: float = 0.1, history: int = 2, future: int = 8,
                 latent_tokens: int = 1, latent_dim: int = 128):
        super().__init__()
        self.history, self.future = history, future
        self.latent_tokens, self.latent_dim = latent_tokens, latent_dim
        length = latent_tokens + history + future  # tokens of the encoder and of the decoder
        # encoder
        self.enc_queries = nn.Parameter(0.02 * torch.randn(latent_tokens, d_model))
        self.enc_hist = nn.Linear(dim_state, d_model)
        self.enc_future = nn.Linear(dim_state, d_model)
        self.enc_pos = SinusoidalPositionalEncoding(d_model, max_len=length)
        self.encoder = _blocks(d_model, depth, heads, ff, dropout)
        self.enc_out = nn.Linear(d_model, 2 * latent_dim)
        # decoder
        self.dec_z = nn.Linear(latent_dim, d_model)
        self.dec_hist = nn.Linear(dim_state, d_model)
        self.dec_queries = nn.Parameter(0.02 * torch.randn(future, d_model))
        self.dec_pos = SinusoidalPositionalEncoding(d_model, max_len=length)
        self.decoder = _blocks(d_model, depth, heads, ff, dropout)
        self.dec_out = nn.Linear(d_model, dim_state)

    def encode(self, history: torch.Tensor, future: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """history (B, H, D), future (B, F, D) -> mu, logvar (B, Lz, Dz)."""
        b = history.shape[0]
        q = self.enc_queries[None].expand(b, -1, -1)  # (B, Lz, d)
        h = self.enc_pos(torch.cat([q, self.enc_hist(history), self.enc_future(future)], dim=1))
        for block in self.encoder:
            h = block(h)
        mu, logvar = self.enc_out(h[:, :self.latent_tokens]).chunk(2, dim=-1)
        return mu, logvar.clamp(-30.0, 20.0)

    def decode(self, z: torch.Tensor, history: torch.Tensor) -> torch.Tensor:
        """z (B, Lz, Dz), history (B, H, D) -> future states (B, F, D)."""
        b = history.shape[0]
        r = self.dec_queries[None].expand(b, -1, -1)  # (B, F, d)
        h = self.dec_pos(torch.cat([self.dec_z(z), self.dec_hist(history), r], dim=1))
        for block in self.decoder:
            h = block(h)
        return self.dec_out(h[:, -self.future:])


class LatentDenoiser(nn.Module):
    """z0_hat (B, Lz, Dz) = G(z_t (B, Lz, Dz), t (B,), history (B, H, D)): a residual MLP."""

    def __init__(self, dim_state: int = 267, d_model: int = 256, depth: int = 4, ff: int = 1024,
                 dropout: float = 0.1, history: int = 2, latent_tokens: int = 1, latent_dim: int = 128,
                 num_timesteps: int = 10):
        super().__init__()
        self.latent_shape = (latent_tokens, latent_dim)
        self.num_timesteps = num_timesteps
        flat = latent_tokens * latent_dim
        self.z_proj = nn.Linear(flat, d_model)
        self.hist_proj = nn.Linear(history * dim_state, d_model)
        self.time_emb = TimestepEmbedding(num_timesteps, d_model)
        self.blocks = nn.ModuleList([
            nn.Sequential(nn.LayerNorm(d_model), nn.Linear(d_model, ff), nn.SiLU(), nn.Dropout(dropout),
                          nn.Linear(ff, d_model))
            for _ in range(depth)
        ])
        self.out = nn.Sequential(nn.LayerNorm(d_model), nn.Linear(d_model, flat))

    def forward(self, z_t: torch.Tensor, t: torch.Tensor, history: torch.Tensor) -> torch.Tensor:
        b = z_t.shape[0]
        if t.dim() == 0:
            t = t.expand(b)
        h = self.z_proj(z_t.flatten(1)) + self.hist_proj(history.flatten(1)) + self.time_emb(t)  # (B, d)
        for block in self.blocks:
            h = h + block(h)
        return self.out(h).reshape(b, *self.latent_shape)


class DARTModel(nn.Module):
    """The VAE and the latent denoiser; ``horizon`` = F decoded states per rollout segment."""

    includes_seed = False  # the F decoded states follow the last history state

    def __init__(self, dim_state: int = 267, d_model: int = 256, depth: int = 4, heads: int = 8,
                 ff: int = 1024, dropout: float = 0.1, history: int = 2, future: int = 8,
                 latent_tokens: int = 1, latent_dim: int = 128, num_timesteps: int = 10):
        super().__init__()
        if history < 1 or future < 1:
            raise ValueError(f"DART needs history >= 1 and future >= 1, got {history} and {future}")
        self.dim_state, self.history, self.future = dim_state, history, future
        self.horizon, self.num_timesteps = future, num_timesteps
        self.latent_shape = (latent_tokens, latent_dim)
        self.vae = PrimitiveVAE(dim_state, d_model, depth, heads, ff, dropout, history, future,
                                latent_tokens, latent_dim)
        self.denoiser = LatentDenoiser(dim_state, d_model, depth, ff, dropout, history, latent_tokens,
                                       latent_dim, num_timesteps)

    @staticmethod
    def _history(history: torch.Tensor) -> torch.Tensor:
        return history[:, None] if history.dim() == 2 else history  # the seed alone when H = 1

    def decode(self, z: torch.Tensor, history: torch.Tensor) -> torch.Tensor:
        return self.vae.decode(z, self._history(history))


class DARTSampler:
    """The rollout's sampler interface for :class:`DARTModel`: a DDPM chain over z, then decoding.

    ``latent_sampler`` is a :class:`primal.diffusion.sampler.DDPMSampler` over the latent schedule.
    Classifier-based guidance acts on state-space x0 estimates, which this chain never forms.
    """

    def __init__(self, latent_sampler) -> None:
        self.latent_sampler = latent_sampler

    def sample(self, model: DARTModel, seed: torch.Tensor, num_steps: int | None = None,
               generator: torch.Generator | None = None, guidance=None) -> torch.Tensor:
        """history (B, H, D) (or the seed (B, D) when H = 1) -> decoded future states (B, F, D)."""
        if guidance is not None:
            raise NotImplementedError("classifier-based guidance is not supported for the DART-style baseline "
                                      "(its diffusion runs in the VAE latent space); use a PRIMAL model")
        history = model._history(seed)
        shape = (history.shape[0], *model.latent_shape)
        z = self.latent_sampler.sample(model.denoiser, history, num_steps, generator=generator, shape=shape)
        with torch.no_grad():
            return model.decode(z, history)
