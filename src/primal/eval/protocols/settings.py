"""What a protocol run is given: its settings and the models under evaluation."""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar

import torch

from primal.body.skeleton import NUM_BETAS
from primal.diffusion.settings import SamplerSettings, sampler_settings
from primal.rollout.settings import GUIDANCE, GuidanceSettings

PROTOCOLS = ("realism", "impulses", "cbg")
ADAPT_PROTOCOLS = ("action", "target")      # adapted models (primal.eval.protocols.adaptation)
DIRECTIONS_DEG = (0.0, 90.0, 180.0, 270.0)  # goal directions relative to the initial facing (cbg, target)


@dataclass(kw_only=True)
class ProtocolSettings:
    """Sizes and switches every protocol run shares (the pipeline fills them from ``conf/eval``).

    Each protocol has its own subclass (:data:`SETTINGS`) with its own fields; build one with
    :func:`protocol_settings` (or the pipeline's ``primal.stages.evaluation.settings_from_cfg``).
    """

    protocol: str
    subsets: dict[str, int]
    num_frames: int
    chunk_frames: int | None = None      # None: = num_frames
    seed: int = 0
    batch_size: int = 256
    betas_std: float = 1.0
    num_betas: int = NUM_BETAS
    selection: str = "random"            # random | first
    gt_floor: str = "none"               # none | initial | min
    device: str = "cpu"

    CONFIG_KEYS: ClassVar[Mapping[str, str]] = {}  # field -> its key in conf/eval/<protocol>, where they differ

    def __post_init__(self) -> None:
        if self.protocol not in SETTINGS:
            raise ValueError(f"unknown protocol {self.protocol!r}; known: {', '.join(SETTINGS)}")
        if not isinstance(self, SETTINGS[self.protocol]):
            raise TypeError(f"the {self.protocol} protocol's settings are {SETTINGS[self.protocol].__name__}, "
                            f"not {type(self).__name__} (protocol_settings() picks it)")
        if self.selection not in ("random", "first"):
            raise ValueError(f"selection must be 'random' or 'first', got {self.selection!r}")
        if self.gt_floor not in ("none", "initial", "min"):
            raise ValueError(f"gt_floor must be 'none', 'initial' or 'min', got {self.gt_floor!r}")
        if self.num_frames < 2:
            raise ValueError(f"num_frames must be >= 2, got {self.num_frames}")
        if self.batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {self.batch_size}")
        self.subsets = {str(k): int(v) for k, v in dict(self.subsets).items()}

    @property
    def chunk(self) -> int:
        return int(self.chunk_frames or self.num_frames)

    @classmethod
    def own_fields(cls) -> tuple[str, ...]:
        """This protocol's fields (not the shared ones)."""
        shared = {f.name for f in fields(ProtocolSettings)}
        return tuple(f.name for f in fields(cls) if f.name not in shared)

    @classmethod
    def config_keys(cls) -> dict[str, str]:
        """{own field: its key in the protocol's ``conf/eval`` block}."""
        return {f: cls.CONFIG_KEYS.get(f, f) for f in cls.own_fields()}

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["chunk_frames"] = self.chunk
        return d


@dataclass(kw_only=True)
class RealismSettings(ProtocolSettings):
    """Tab. 1: the shared fields only."""

    protocol: str = "realism"


@dataclass(kw_only=True)
class ImpulsesSettings(ProtocolSettings):
    """Tab. 2: which impulses (empty: every impulse defined)."""

    protocol: str = "impulses"
    impulse_names: list[str] = field(default_factory=list)

    CONFIG_KEYS: ClassVar[Mapping[str, str]] = {"impulse_names": "names"}


@dataclass(kw_only=True)
class CbgSettings(ProtocolSettings):
    """CBG control: goals (directions x speeds) and how they are guided (defaults: :class:`GuidanceSettings`)."""

    protocol: str = "cbg"
    directions_deg: list[float] = field(default_factory=lambda: list(DIRECTIONS_DEG))
    speeds: list[float] = field(default_factory=lambda: [1.0, 4.0])
    facing: bool = True                  # also guide the facing towards the movement direction
    w_move: float = GUIDANCE.w_move
    w_facing: float = GUIDANCE.w_facing
    horizontal: bool = GUIDANCE.horizontal
    guidance_mode: str = GUIDANCE.mode   # gradient (docs/control.md, the release) | projection
    max_dv: float = GUIDANCE.max_dv
    max_turn_deg: float = GUIDANCE.max_turn_deg
    guidance_final: bool = GUIDANCE.final
    unguided_reference: bool = True      # also roll out every state without guidance (reference row)

    @property
    def guidance(self) -> GuidanceSettings:
        """How the goals are guided."""
        return GuidanceSettings(mode=self.guidance_mode, w_move=self.w_move, w_facing=self.w_facing,
                                horizontal=self.horizontal, max_dv=self.max_dv, max_turn_deg=self.max_turn_deg,
                                final=self.guidance_final)


@dataclass(kw_only=True)
class AdaptSettings(ProtocolSettings):
    """The adapted models' protocols: their CFG scale."""

    gamma: float = 1.0


@dataclass(kw_only=True)
class ActionSettings(AdaptSettings):
    """Tab. 3: every action from every initial state."""

    protocol: str = "action"


@dataclass(kw_only=True)
class TargetSettings(AdaptSettings):
    """Target reaching: directions x distances, and the success radius (m)."""

    protocol: str = "target"
    directions_deg: list[float] = field(default_factory=lambda: list(DIRECTIONS_DEG))
    distances: list[float] = field(default_factory=lambda: [1.0, 1.5])
    success_radius: float = 0.3


SETTINGS: dict[str, type[ProtocolSettings]] = {
    "realism": RealismSettings, "impulses": ImpulsesSettings, "cbg": CbgSettings,
    "action": ActionSettings, "target": TargetSettings}


def protocol_settings(protocol: str, **kw) -> ProtocolSettings:
    """The settings of ``protocol``: its own dataclass (:data:`SETTINGS`) with the fields ``kw``."""
    if protocol not in SETTINGS:
        raise ValueError(f"unknown protocol {protocol!r}; known: {', '.join(SETTINGS)}")
    return SETTINGS[protocol](protocol=protocol, **kw)


@dataclass
class EvalModel:
    """A generator under evaluation: anything with ``.generate(...)`` and ``required_frames``.
    ``control``: for an adapted model, per-sequence controls (labels (B,) or world targets (B, 2))
    -> the rollout's conditioner (the adaptor bound to them); None: the model takes no control."""

    name: str
    generator: Any
    checkpoint: str = ""
    control: Callable[[Any], Any] | None = None

    @property
    def required_frames(self) -> int:
        return int(getattr(self.generator, "required_frames", 2))

    @property
    def num_steps(self) -> int | None:
        cfg = getattr(self.generator, "cfg", None)
        steps = getattr(cfg, "num_steps", None) if cfg is not None else None
        return int(steps) if steps is not None else getattr(self.generator, "num_steps", None)


def checkpoint_path(model_dir: str | Path, name: str) -> Path:
    """Where model ``name``'s checkpoint lives: ``<model_dir>/<name>/model.ckpt``."""
    return Path(model_dir) / name / "model.ckpt"


def load_models(names: Sequence[str], model_dir: str | Path, device: str = "cpu", num_steps: int | None = None,
                model_num_steps: Mapping[str, int | None] | None = None, spacing: str | None = None,
                ema: bool = True, rollout_overrides: Mapping[str, Any] | None = None,
                skip_missing: bool = True, sampler: SamplerSettings | Mapping | None = None,
                runtime: str = "torch") -> tuple[list[EvalModel], dict[str, str]]:
    """Load the generators of ``names`` (those whose checkpoint exists) -> (models, skipped {name: why}).

    ``sampler`` (:class:`SamplerSettings`; None: the defaults) with ``num_steps`` / ``spacing``
    when given samples every model, except that ``model_num_steps`` sets the K of the models it
    names (``None`` there: the model's own full schedule, e.g. the 10-step baselines);
    ``rollout_overrides``: :class:`primal.rollout.generator.RolloutConfig` fields; ``runtime``: what
    runs every denoiser (torch | onnx | onnx-int8, :func:`primal.rollout.factory.load_generator`)."""
    from primal.rollout.factory import load_generator

    base = sampler_settings(sampler, num_steps=num_steps, spacing=spacing)
    models, skipped = [], {}
    per_model = dict(model_num_steps or {})
    for name in names:
        ckpt = checkpoint_path(model_dir, name)
        if not ckpt.is_file():
            if not skip_missing:
                raise FileNotFoundError(f"{ckpt}: checkpoint of model {name!r} not found "
                                        f"(train it with `dvc repro pretrain@{name}`)")
            skipped[name] = f"{ckpt} not found"
            continue
        own = replace(base, num_steps=per_model[name]) if name in per_model else base
        gen = load_generator(str(ckpt), device, own, ema=ema, runtime=runtime, **dict(rollout_overrides or {}))
        models.append(EvalModel(name, gen, str(ckpt)))
    return models, skipped


def random_betas(n: int, num_betas: int, std: float = 1.0, seed: int = 0) -> torch.Tensor:
    """(n, num_betas) betas ~ N(0, std^2 I) from a generator seeded with ``seed``."""
    g = torch.Generator().manual_seed(int(seed))
    return torch.randn(n, num_betas, generator=g) * float(std)
