"""Induced impulses as data (docs/control.md): velocity kicks added to the seed's joint velocities.

An impulse is a named list of terms ``{joints: [...], velocity: [x, y, z], unit: m/frame | m/s}``
in the canonical frame of the first segment (x left, y up, z forward). Joints are indices 0..21
or SMPL-X joint names. Terms that name the same joint add up. The rollout applies an impulse to
the first segment's seed only. The five of the paper/release live in ``conf/control/impulses.yaml``.

Units: the state's velocity channel holds ``m/frame * vel_unit_scale`` (1 for the released
models, 30 when the model was trained in m/s); :func:`apply_impulse` converts each term.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import torch

from primal.body.skeleton import JOINT_NAMES, NUM_JOINTS
from primal.motion.layout import FPS, LAYOUT, StateLayout

UNITS = ("m/frame", "m/s")


@dataclass(frozen=True)
class ImpulseTerm:
    """One velocity (3,) added to each of ``joints``, in ``unit`` (``m/frame`` or ``m/s``)."""

    joints: tuple[int, ...]
    velocity: tuple[float, float, float]
    unit: str = "m/frame"

    def per_frame(self, fps: float = FPS) -> tuple[float, float, float]:
        """The velocity in metres per frame."""
        s = 1.0 if self.unit == "m/frame" else 1.0 / fps
        return tuple(v * s for v in self.velocity)  # type: ignore[return-value]


@dataclass(frozen=True)
class Impulse:
    """A named impulse: a tuple of :class:`ImpulseTerm`."""

    name: str
    terms: tuple[ImpulseTerm, ...]

    def delta(self, vel_unit_scale: float = 1.0, fps: float = FPS, num_joints: int = NUM_JOINTS,
              device=None, dtype=torch.float32) -> torch.Tensor:
        """(num_joints, 3) velocity change in the state's units (m/frame x ``vel_unit_scale``)."""
        d = torch.zeros(num_joints, 3, dtype=torch.float64)
        for term in self.terms:
            v = torch.tensor(term.per_frame(fps), dtype=torch.float64) * vel_unit_scale
            for j in term.joints:
                if not 0 <= j < num_joints:
                    raise ValueError(f"impulse {self.name!r}: joint index {j} out of range 0..{num_joints - 1}")
                d[j] += v
        return d.to(device=device, dtype=dtype)


def _joint(name: str, j, num_joints: int) -> int:
    if isinstance(j, str):
        if j in JOINT_NAMES:
            return JOINT_NAMES.index(j)
        raise ValueError(f"impulse {name!r}: unknown joint {j!r}; use an index 0..{num_joints - 1} "
                         f"or one of {', '.join(JOINT_NAMES)}")
    integral = isinstance(j, int) or (isinstance(j, float) and j.is_integer())
    if isinstance(j, bool) or not integral:
        raise ValueError(f"impulse {name!r}: unknown joint {j!r}; joints are indices 0..{num_joints - 1} or names")
    j = int(j)
    if not 0 <= j < num_joints:
        raise ValueError(f"impulse {name!r}: unknown joint index {j}; valid indices are 0..{num_joints - 1}")
    return j


def make_impulse(name: str, terms, num_joints: int = NUM_JOINTS) -> Impulse:
    """Validate one impulse given as a list of term mappings (or a single mapping)."""
    if isinstance(terms, Mapping):
        terms = [terms]
    if isinstance(terms, (str, bytes)) or not isinstance(terms, Sequence) or len(terms) == 0:
        raise ValueError(f"impulse {name!r}: expected a non-empty list of {{joints, velocity, unit}} terms")
    out = []
    for k, t in enumerate(terms):
        if not isinstance(t, Mapping):
            raise ValueError(f"impulse {name!r}, term {k}: expected a mapping with joints, velocity, unit")
        extra = set(t) - {"joints", "velocity", "unit"}
        if extra:
            raise ValueError(f"impulse {name!r}, term {k}: unknown keys {sorted(extra)}")
        if "joints" not in t or "velocity" not in t:
            raise ValueError(f"impulse {name!r}, term {k}: needs both 'joints' and 'velocity'")
        joints = t["joints"]
        if isinstance(joints, (int, str)):
            joints = [joints]
        joints = tuple(_joint(name, j, num_joints) for j in joints)
        if not joints:
            raise ValueError(f"impulse {name!r}, term {k}: empty joint list")
        vel = t["velocity"]
        try:
            vel = tuple(float(v) for v in vel)
        except (TypeError, ValueError):
            raise ValueError(f"impulse {name!r}, term {k}: velocity must be three numbers, got {vel!r}") from None
        if len(vel) != 3 or not all(math.isfinite(v) for v in vel):
            raise ValueError(f"impulse {name!r}, term {k}: velocity must be three finite numbers, got {vel!r}")
        unit = t.get("unit", "m/frame")
        if unit not in UNITS:
            raise ValueError(f"impulse {name!r}, term {k}: unit must be one of {UNITS}, got {unit!r}")
        out.append(ImpulseTerm(joints=joints, velocity=vel, unit=unit))  # type: ignore[arg-type]
    return Impulse(name=name, terms=tuple(out))


def impulses_from_mapping(mapping, source: str = "<mapping>") -> dict[str, Impulse]:
    """``{name: [terms]}`` (optionally under a top-level ``impulses`` key) -> {name: Impulse}."""
    if isinstance(mapping, Mapping) and set(mapping) == {"impulses"}:
        mapping = mapping["impulses"]
    if not isinstance(mapping, Mapping):
        raise ValueError(f"{source}: expected a mapping of impulse name -> list of terms")
    try:
        return {str(n): make_impulse(str(n), terms) for n, terms in mapping.items()}
    except ValueError as e:
        raise ValueError(f"{source}: {e}") from None


def load_impulses(path: str | Path) -> dict[str, Impulse]:
    """Read impulses from a YAML file such as ``conf/control/impulses.yaml``."""
    import yaml

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: impulse file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: not valid YAML ({e})") from None
    return impulses_from_mapping(data, source=str(path))


def apply_impulse(seed: torch.Tensor, impulse, vel_unit_scale: float = 1.0,
                  layout: StateLayout = LAYOUT, fps: float = FPS) -> torch.Tensor:
    """Add an impulse to the joint velocities of seeds (B, D); returns a new tensor.

    ``impulse``: an :class:`Impulse` for all sequences, ``None`` (no change), or a list of B
    entries (``Impulse`` or ``None``) for per-sequence impulses. Only the velocity channel of the
    named joints changes. ``vel_unit_scale`` is the state's velocity unit (1: m/frame, 30: m/s).
    """
    if impulse is None:
        return seed
    nj = layout.num_joints
    if isinstance(impulse, Impulse):
        delta = impulse.delta(vel_unit_scale, fps, nj, seed.device, seed.dtype).expand(seed.shape[0], nj, 3)
    else:
        impulse = list(impulse)
        if len(impulse) != seed.shape[0]:
            raise ValueError(f"per-sequence impulses: got {len(impulse)} for a batch of {seed.shape[0]}")
        zero = torch.zeros(nj, 3, device=seed.device, dtype=seed.dtype)
        for k, imp in enumerate(impulse):
            if imp is not None and not isinstance(imp, Impulse):
                raise TypeError(f"per-sequence impulse {k}: expected Impulse or None, got {type(imp).__name__}")
        delta = torch.stack([zero if imp is None else imp.delta(vel_unit_scale, fps, nj, seed.device, seed.dtype)
                             for imp in impulse])
    out = seed.clone()
    out[..., layout.vels] += delta.reshape(seed.shape[0], -1)
    return out
