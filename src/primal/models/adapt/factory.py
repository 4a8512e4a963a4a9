"""Build an adaptor around a base denoiser: ``build_adaptor(base, method, control, num_actions)``."""
from __future__ import annotations

from torch import nn

from primal.models.adapt.base import Adaptor
from primal.models.adapt.controlnet import ControlNetAdaptor
from primal.models.adapt.controls import build_control
from primal.models.adapt.finetune import FinetuneAdaptor
from primal.models.adapt.omnicontrolnet import OmniControlNetAdaptor

ADAPTORS: dict[str, type[Adaptor]] = {"controlnet": ControlNetAdaptor, "omnicontrolnet": OmniControlNetAdaptor,
                                      "finetune": FinetuneAdaptor}


def build_adaptor(base: nn.Module, method: str = "controlnet", control: str = "action",
                  num_actions: int = 5) -> Adaptor:
    """Wrap ``base`` (modified in place: frozen, or trained by the finetuning baseline)."""
    if method not in ADAPTORS:
        raise ValueError(f"unknown adaptor method {method!r}; expected one of {sorted(ADAPTORS)}")
    cls = ADAPTORS[method]
    emb = build_control(control, base.d_model, num_actions, zero_init=not cls.frozen_base)
    return cls(base, emb)
