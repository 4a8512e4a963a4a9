"""Adaptation of a frozen base denoiser to new controls (docs/adaptation.md)."""
from primal.models.adapt.base import Adaptor
from primal.models.adapt.controls import ActionControl, TargetControl, rescale_target
from primal.models.adapt.factory import ADAPTORS, build_adaptor
from primal.models.adapt.guided import GuidedAdaptor

__all__ = ["ADAPTORS", "ActionControl", "Adaptor", "GuidedAdaptor", "TargetControl", "build_adaptor",
           "rescale_target"]
