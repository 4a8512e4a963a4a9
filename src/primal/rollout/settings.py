"""How classifier-based guidance steers: the one place its defaults live (torch-free).

:class:`GuidanceSettings` is what every CBG user reads: :class:`primal.rollout.guidance.GuidanceTarget`
and :class:`~primal.rollout.guidance.ProjectionGuidance` take their defaults from it,
``primal generate``'s and the demo's ``goal`` blocks are read into it
(:func:`primal.rollout.goals.guidance_schedule`), and the CBG protocol's settings
(:class:`primal.eval.protocols.settings.CbgSettings`, ``conf/eval`` ``cbg``) default to it.
docs/control.md describes both modes.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields

MODES = ("gradient", "projection")
W_MOVE = 50.0     # the release's movement weight (m/frame units); projection: 50 = the full correction
W_FACING = 25.0   # the release's facing weight


@dataclass(frozen=True)
class GuidanceSettings:
    """CBG's mode and numbers (docs/control.md)."""

    mode: str = "projection"          # projection: x0 turned / sheared towards the goal (ProjectionGuidance;
                                      # it steers, reports/diagnostics/cbg_long) | gradient: docs/control.md, the release
    w_move: float = W_MOVE
    w_facing: float = W_FACING
    horizontal: bool = False          # gradient: only the xz part of the mean velocity counts
    exact_mean_gradient: bool = False  # gradient: the true 1/(22 N) mean gradient (the release drops it)
    max_dv: float = 1.0               # projection: m/s of speed change per segment at most
    max_turn_deg: float = 45.0        # projection: degrees of turn per segment at most
    final: bool = True                # projection: also correct the sampler's last estimate

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"unknown guidance mode {self.mode!r}; expected one of {MODES}")

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @classmethod
    def pick(cls, mapping: Mapping) -> GuidanceSettings:
        """The settings of a ``goal`` mapping that holds them among other keys: the fields found in
        it, as their types (str, float, bool)."""
        cast = {"str": str, "float": float, "bool": bool}
        return cls(**{f.name: cast[f.type](mapping[f.name]) for f in fields(cls) if f.name in mapping})

    def as_dict(self) -> dict:
        """The fields, as keyword arguments (no copies: a weight may be a per-sequence tensor)."""
        return {k: getattr(self, k) for k in self.field_names()}


GUIDANCE = GuidanceSettings()  # the defaults
