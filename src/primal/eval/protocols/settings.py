"""What a protocol run is given: its settings and the models under evaluation."""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch

from primal.body.skeleton import NUM_BETAS
from primal.rollout.guidance import W_FACING, W_MOVE

PROTOCOLS = ("realism", "impulses", "cbg")
ADAPT_PROTOCOLS = ("action", "target")      # adapted models (primal.eval.protocols.adaptation)
CBG_KEYS = ("directions_deg", "speeds", "facing", "w_move", "w_facing", "horizontal", "guidance_mode", "max_dv",
            "max_turn_deg", "guidance_final", "unguided_reference")


@dataclass
class ProtocolSettings:
    """Sizes and switches of one protocol run (the pipeline fills them from ``conf/eval``)."""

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
    # impulses
    impulse_names: list[str] = field(default_factory=list)
    # cbg
    directions_deg: list[float] = field(default_factory=lambda: [0.0, 90.0, 180.0, 270.0])
    speeds: list[float] = field(default_factory=lambda: [1.0, 4.0])
    facing: bool = True
    w_move: float = W_MOVE
    w_facing: float = W_FACING
    horizontal: bool = False
    guidance_mode: str = "gradient"      # gradient (docs/control.md, the release) | projection
    max_dv: float = 1.0                  # projection: m/s of speed change per segment at most
    max_turn_deg: float = 45.0           # projection: degrees of turn per segment at most
    guidance_final: bool = True          # projection: also correct the sampler's last estimate
    unguided_reference: bool = True
    # action / target: the adaptors' CFG scale; target: distances (m) and the success radius (m)
    gamma: float = 1.0
    distances: list[float] = field(default_factory=lambda: [1.0, 1.5])
    success_radius: float = 0.3

    def __post_init__(self) -> None:
        if self.protocol not in PROTOCOLS + ADAPT_PROTOCOLS:
            raise ValueError(f"unknown protocol {self.protocol!r}; known: {', '.join(PROTOCOLS + ADAPT_PROTOCOLS)}")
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

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["chunk_frames"] = self.chunk
        if self.protocol != "impulses":
            d.pop("impulse_names")
        drop = set()
        if self.protocol != "cbg":
            drop |= set(CBG_KEYS) - ({"directions_deg"} if self.protocol == "target" else set())
        if self.protocol not in ADAPT_PROTOCOLS:
            drop.add("gamma")
        if self.protocol != "target":
            drop |= {"distances", "success_radius"}
        for k in drop:
            d.pop(k)
        return d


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
                model_num_steps: Mapping[str, int | None] | None = None, spacing: str = "trailing",
                ema: bool = True, rollout_overrides: Mapping[str, Any] | None = None,
                skip_missing: bool = True) -> tuple[list[EvalModel], dict[str, str]]:
    """Load the generators of ``names`` (those whose checkpoint exists) -> (models, skipped {name: why}).

    ``num_steps`` applies to every model unless ``model_num_steps`` names it (``None`` there: the
    model's own full schedule, e.g. the 10-step baselines)."""
    from primal.rollout.factory import load_generator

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
        steps = per_model[name] if name in per_model else num_steps
        gen = load_generator(str(ckpt), device, num_steps=steps, ema=ema, spacing=spacing,
                             **dict(rollout_overrides or {}))
        models.append(EvalModel(name, gen, str(ckpt)))
    return models, skipped


def random_betas(n: int, num_betas: int, std: float = 1.0, seed: int = 0) -> torch.Tensor:
    """(n, num_betas) betas ~ N(0, std^2 I) from a generator seeded with ``seed``."""
    g = torch.Generator().manual_seed(int(seed))
    return torch.randn(n, num_betas, generator=g) * float(std)
