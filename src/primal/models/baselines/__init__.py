"""Baselines with PRIMAL's state representation, data and pretraining stage (docs/models.md#baselines).

- ``dip``:  :class:`DiPDenoiser`, diffusion over N future states given M past states
            (the paper's DiP: M = 20, N = 40, 10 diffusion steps).
- ``dart``: :class:`DARTModel`, a VAE over primitives of 2 history + 8 future states and a
            10-step latent diffusion model.

Both declare ``history`` (M), ``horizon`` (the states one rollout segment returns) and
``includes_seed = False`` for :class:`primal.rollout.generator.Rollout`, which conditions them on
the last ``history`` world frames in the canonical frame of the last one; training windows hold
``history + future`` canonical states in that same frame (``history + future + 1`` loaded frames).
Registered in :mod:`primal.models.registry`; Lightning modules: :mod:`primal.train.baseline_modules`;
configs: ``conf/model/{dip,dart}.yaml``.
"""
from __future__ import annotations

from dataclasses import dataclass

from primal.models.baselines.dart import DARTModel, DARTSampler, LatentDenoiser, PrimitiveVAE
from primal.models.baselines.dip import DiPDenoiser
from primal.motion.layout import LAYOUT


@dataclass
class DiPConfig:
    kind: str = "dip"
    dim_state: int = LAYOUT.dim
    d_model: int = 256
    depth: int = 10
    heads: int = 8
    ff: int = 2048
    dropout: float = 0.1
    history: int = 20  # M past states (DiP: 20)
    future: int = 40  # N generated states per segment (DiP: 40)
    num_timesteps: int = 10  # T of DiP's diffusion


@dataclass
class DARTConfig:
    kind: str = "dart"
    dim_state: int = LAYOUT.dim
    d_model: int = 256
    depth: int = 4  # layers of the VAE encoder, of its decoder and blocks of the latent MLP
    heads: int = 8
    ff: int = 1024
    dropout: float = 0.1
    history: int = 2
    future: int = 8
    latent_tokens: int = 1
    latent_dim: int = 128
    num_timesteps: int = 10  # T of the latent diffusion
    kl_weight: float = 1e-4  # training only: weight of the KL term of the VAE loss
    latent_weight: float = 1.0  # training only: weight of the latent diffusion loss


__all__ = ["DARTConfig", "DARTModel", "DARTSampler", "DiPConfig", "DiPDenoiser", "LatentDenoiser", "PrimitiveVAE"]
