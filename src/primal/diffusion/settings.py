"""How a K-step chain is sampled: the one place the sampler's defaults live (torch-free).

:class:`SamplerSettings` travels whole from a config to the sampler: the pipeline's ``sampler``
group is ``SamplerSettings(**cfg.sampler)``; ``primal generate`` / ``primal demo`` keep the same
keys at their top level (:meth:`SamplerSettings.pick`); :func:`primal.rollout.factory.load_generator`
builds the sampler of a checkpoint from it (:class:`primal.diffusion.sampler.DDPMSampler`, whose
module docstring explains each field). A config sets only the fields it changes.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

SPACINGS = ("trailing", "linspace", "leading")


@dataclass(frozen=True)
class SamplerSettings:
    """The sampler's knobs (docs/diffusion.md#sampling); the defaults are the ones everything uses."""

    num_steps: int | None = None     # K denoising steps per segment; None: the model's own T
    spacing: str = "trailing"        # timestep spacing of a K-step chain: trailing | linspace | leading (release bug)
    temperature: float = 1.0         # x the noise on steps t >= temperature_from_t (1: the DDPM posterior)
    temperature_from_t: int = 0

    def __post_init__(self) -> None:
        k = self.num_steps
        if k is not None and (isinstance(k, bool) or not isinstance(k, int) or k < 1):
            raise ValueError(f"num_steps must be a positive integer (or None: the model's T), got {k!r}")
        if self.spacing not in SPACINGS:
            raise ValueError(f"unknown spacing {self.spacing!r}; expected one of {SPACINGS}")
        if not (math.isfinite(self.temperature) and self.temperature > 0):
            raise ValueError(f"temperature must be a positive number, got {self.temperature}")
        if not 0 <= int(self.temperature_from_t) == self.temperature_from_t:
            raise ValueError(f"temperature_from_t must be a timestep >= 0, got {self.temperature_from_t}")
        object.__setattr__(self, "temperature", float(self.temperature))  # frozen: normalise the YAML's numbers
        object.__setattr__(self, "temperature_from_t", int(self.temperature_from_t))

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @classmethod
    def pick(cls, mapping: Mapping, **changes) -> SamplerSettings:
        """The settings of a config that holds them among other keys (``primal generate``'s top
        level): the fields found in ``mapping``, then ``changes`` (None: not changed)."""
        return sampler_settings({k: mapping[k] for k in cls.field_names() if k in mapping}, **changes)


def sampler_settings(base: SamplerSettings | Mapping | None = None, **changes) -> SamplerSettings:
    """``base`` (settings, a mapping of their fields, or None: the defaults) with the ``changes``
    that are not None (a caller's ``num_steps=None`` keeps the base's)."""
    if base is None:
        base = SamplerSettings()
    elif isinstance(base, Mapping):
        base = SamplerSettings(**base)
    elif not isinstance(base, SamplerSettings):
        raise TypeError(f"expected SamplerSettings, a mapping of its fields or None, got {type(base).__name__}")
    changes = {k: v for k, v in changes.items() if v is not None}
    return replace(base, **changes) if changes else base
