"""Model kinds: one entry per kind maps it to its config, network, sampler and training module.

Adding a kind is one :func:`register` call (plus its ``conf/model/<kind>.yaml``): training
(``pipelines/pretrain.py``), loading for inference (:mod:`primal.models.checkpoint`), rollouts and
tables look the kind up here. The Lightning module is named by an import path, so inference never
imports the training stack.
"""
from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields, is_dataclass
from typing import Any

from torch import nn

from primal.diffusion.settings import SamplerSettings


@dataclass(frozen=True)
class ModelKind:
    """What the pipeline needs to know about one kind of model."""

    name: str
    config: type                               # dataclass of the network settings (conf/model/<kind>.yaml)
    network: Callable[..., nn.Module]          # network class, called with the config's network fields
    training_module: str                       # "module:Class" of its Lightning module (training only)
    sampler: str = "ddpm"                      # "ddpm" (state diffusion) | "dart" (latent diffusion)
    baseline: bool = False                     # own windows (history + future) and diffusion chain, raw states
    training_keys: tuple[str, ...] = ()        # config fields of the objective, not of the network


_KINDS: dict[str, ModelKind] = {}
_BUILTIN = False


def register(kind: ModelKind) -> ModelKind:
    """Add (or replace) a model kind."""
    _KINDS[kind.name] = kind
    return kind


def model_kind(name: str) -> ModelKind:
    """The registered kind ``name`` (a clear error naming the known ones otherwise)."""
    _register_builtin()
    if name not in _KINDS:
        raise ValueError(f"unknown model kind {name!r}; known: {', '.join(sorted(_KINDS))}")
    return _KINDS[name]


def kinds() -> tuple[str, ...]:
    _register_builtin()
    return tuple(_KINDS)


def model_config(cfg: Mapping | Any):
    """The config dataclass of ``cfg`` (a mapping with ``kind``, or a config instance); unknown keys: error."""
    if is_dataclass(cfg):
        return cfg
    kind = model_kind(cfg.get("kind", "incontext"))
    known = {f.name for f in fields(kind.config)}
    unknown = set(cfg) - known
    if unknown:
        raise ValueError(f"unknown {kind.name} config keys {sorted(unknown)}; expected {sorted(known)}")
    return kind.config(**dict(cfg))


def build_network(cfg: Mapping | Any, normalize: bool = False) -> nn.Module:
    """The network of a model config (mapping or dataclass). ``normalize``: it diffuses standardised
    states, so it carries a :class:`~primal.motion.normalization.StateNormalizer` (whose statistics
    are fitted before training and saved with the weights); the baselines never do."""
    from primal.motion.normalization import StateNormalizer

    cfg = model_config(cfg)
    kwargs = asdict(cfg)
    kind = model_kind(kwargs.pop("kind"))
    for key in kind.training_keys:
        kwargs.pop(key)
    net = kind.network(**kwargs)
    if normalize and not kind.baseline:
        net.normalizer = StateNormalizer(net.dim_state)
    return net


def make_sampler(kind: str, num_timesteps: int, settings: SamplerSettings | None = None):
    """The sampler of kind ``kind``'s rollouts over its ``num_timesteps``-step training schedule,
    as ``settings`` say (None: the defaults of :class:`primal.diffusion.settings.SamplerSettings`)."""
    from primal.diffusion.sampler import DDPMSampler
    from primal.diffusion.schedule import NoiseSchedule

    ddpm = DDPMSampler.from_settings(NoiseSchedule(num_timesteps), settings or SamplerSettings())
    if model_kind(kind).sampler == "dart":
        from primal.models.baselines import DARTSampler

        return DARTSampler(ddpm)
    return ddpm


def training_module(name: str) -> type:
    """The Lightning module class that trains kind ``name`` (imports the training stack)."""
    module, cls = model_kind(name).training_module.split(":")
    return getattr(importlib.import_module(module), cls)


def _register_builtin() -> None:
    global _BUILTIN
    if _BUILTIN:
        return
    _BUILTIN = True
    from primal.models.adaln import AdaLNDenoiser
    from primal.models.baselines import DARTConfig, DARTModel, DiPConfig, DiPDenoiser
    from primal.models.config import DenoiserConfig, InContextConfig
    from primal.models.incontext import InContextDenoiser

    for kind in (
        ModelKind("incontext", InContextConfig, InContextDenoiser, "primal.train.module:MotorModule"),
        ModelKind("adaln", DenoiserConfig, AdaLNDenoiser, "primal.train.module:MotorModule"),
        ModelKind("dip", DiPConfig, DiPDenoiser, "primal.train.baseline_modules:DiPModule", baseline=True),
        ModelKind("dart", DARTConfig, DARTModel, "primal.train.baseline_modules:DARTModule", sampler="dart",
                  baseline=True, training_keys=("kl_weight", "latent_weight")),
    ):
        _KINDS.setdefault(kind.name, kind)
