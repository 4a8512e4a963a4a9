"""Checkpoint -> ready-to-run motion generator: the one entry point for CLI, protocols, benchmarks."""
from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import fields, replace

import torch

from primal.diffusion.settings import SamplerSettings, sampler_settings
from primal.rollout.generator import Rollout, RolloutConfig

ROLLOUT_FIELDS = tuple(f.name for f in fields(RolloutConfig))


def load_generator(checkpoint: str, device: str = "cpu", sampler: SamplerSettings | Mapping | None = None,
                   ema: bool = True, runtime: str = "torch", **overrides) -> Rollout:
    """A :class:`Rollout` over a trained checkpoint (EMA weights by default) of any model kind.

    ``runtime``: what runs the denoiser, ``torch`` (the module) or, on the CPU, ``onnx`` / ``onnx-int8``
    (its exported graph on ONNX Runtime, :mod:`primal.models.onnx_runtime`); ``generator.runtime``.

    ``sampler``: how each segment is sampled (:class:`SamplerSettings`, a mapping of its fields, or
    None: the defaults), passed whole. ``overrides``: fields of :class:`SamplerSettings`
    (``num_steps=``, ``spacing=``, ``temperature=``, ``temperature_from_t=``; None: the sampler's)
    replace those of ``sampler``; the others set :class:`RolloutConfig` fields (``snap=False``, ...).
    The rollout needs ``generator.required_frames`` initial world frames per sequence: 2 for
    PRIMAL's models, history + 1 for the baselines (docs/models.md#baselines). ``num_steps``
    defaults to the model's T; the baselines are defined by their own short chains (T = 10), so a
    larger ``num_steps`` (e.g. the 50 steps of PRIMAL's evaluation) is capped at their T with a
    warning. The settings used (K capped) are ``generator.sampler_settings``.
    """
    from primal.models.checkpoint import load_trained
    from primal.models.onnx_runtime import cache_dir_of, check_runtime, on_runtime

    if check_runtime(runtime) != "torch" and torch_device(device).type != "cpu":
        raise ValueError(f"runtime={runtime} runs on the CPU (onnxruntime's CPU provider); use device=cpu or runtime=torch")

    names = SamplerSettings.field_names()
    settings = sampler_settings(sampler, **{k: v for k, v in overrides.items() if k in names})
    rollout_overrides = {k: v for k, v in overrides.items() if k not in names}
    unknown = sorted(set(rollout_overrides) - set(ROLLOUT_FIELDS))
    if unknown:
        raise ValueError(f"unknown rollout settings {unknown}; known: sampler {', '.join(names)}; "
                         f"rollout {', '.join(f for f in ROLLOUT_FIELDS if f not in names)}")
    trained = load_trained(checkpoint, ema=ema, device=device)
    train = trained.hparams["train"]
    T = trained.num_timesteps
    steps = settings.num_steps or T
    kind = trained.kind.name
    if trained.kind.baseline and steps > T:
        warnings.warn(f"{checkpoint}: the {kind} baseline samples at most its {T} trained steps; "
                      f"num_steps={steps} capped at {T}", stacklevel=2)
        steps = T
    cfg = replace(RolloutConfig(num_steps=steps, vel_scale=train.get("vel_scale", 1.0)), **rollout_overrides)
    sampler_obj = trained.sampler(settings)
    network = on_runtime(trained.network, runtime, cache_dir_of(checkpoint))
    rollout = Rollout(network, sampler_obj, trained.body, cfg)
    rollout.checkpoint = checkpoint
    rollout.runtime = runtime
    rollout.kind = kind
    rollout.sampler_settings = replace(settings, num_steps=steps)
    return rollout


def torch_device(name: str) -> torch.device:
    """Validate a device name from the config (clear error when CUDA is asked for but absent)."""
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise RuntimeError(f"device={name} asked for, but torch sees no CUDA device; use device=cpu")
    return torch.device(name)
