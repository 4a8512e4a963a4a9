"""User goals (speed, direction, turn, facing; a schedule over frames) -> the rollout's guidance.

Directions are world yaws about +Y in degrees (0 = world +z, 90 = world +x); ``turn`` is relative
to the initial facing (+90 = the body's left). :func:`guidance_schedule` turns a ``goal`` mapping
(``primal generate goal.*``, the demo's controls) into the ``(segment, start_frame) ->
GuidanceTarget | None`` callable that :meth:`primal.rollout.generator.Rollout.segments` takes.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import torch

from primal.motion.canonical import canonical_frame
from primal.rollout.guidance import MODES, GuidanceTarget
from primal.rollout.settings import GuidanceSettings

GOAL_KEYS = ("speed", "direction", "turn", "facing")


class GoalError(ValueError):
    """A malformed goal (the message names the offending key)."""


def yaw_direction(deg: float) -> torch.Tensor:
    """World unit vector of a yaw about +y in degrees: 0 -> +z, 90 -> +x."""
    a = math.radians(float(deg))
    return torch.tensor([math.sin(a), 0.0, math.cos(a)])


def yaw_deg(x: float, z: float) -> float:
    """The yaw in degrees (0 = +z, 90 = +x) of the ground direction (x, z): inverse of :func:`yaw_direction`."""
    return math.degrees(math.atan2(float(x), float(z)))


def initial_heading_deg(transl: torch.Tensor, rotmats: torch.Tensor, betas: torch.Tensor, body) -> float:
    """World yaw (degrees) of the facing (hips -> canonical z axis) of the last frame of an initial
    state: transl (n, 3), rotmats (n, 22, 3, 3), betas (K,)."""
    with torch.no_grad():
        b = betas[None, : getattr(body, "num_betas", betas.shape[-1])]
        j = body.joints_from_rotmats(b, transl[-2:-1], rotmats[-2:-1])  # (1, 22, 3)
        z = canonical_frame(j[0]).rot[:, 2]
    return yaw_deg(z[0], z[2])


def _number(v, what: str):
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise GoalError(f"{what} must be a number or null, got {v!r}")
    return float(v)


def guidance_schedule(goal: Mapping, heading_deg: float) -> Callable | None:
    """``goal`` mapping -> a guidance schedule ``(segment, start_frame) -> GuidanceTarget | None``
    (None when no goal is set).

    ``heading_deg``: the initial facing (world yaw), the movement direction when only a speed is
    set. ``goal.schedule``: entries ``{frame, speed, direction, turn, facing}`` that replace the
    base goal from their frame on. ``turn`` replaces ``direction`` (giving both is an error).
    The guidance fields of ``goal`` (``mode``, ``w_move``, ...: :func:`goal_guidance`) apply to all.
    """
    schedule = goal.get("schedule") or []
    if not isinstance(schedule, Sequence) or isinstance(schedule, (str, bytes)):
        raise GoalError(f"goal.schedule must be a list of {{frame, speed, direction, facing}}, got {schedule!r}")
    entries = []
    for k, e in enumerate(schedule):
        if not isinstance(e, Mapping) or "frame" not in e:
            raise GoalError(f"goal.schedule[{k}] must be a mapping with a 'frame' key, got {e!r}")
        extra = set(e) - {"frame", *GOAL_KEYS}
        if extra:
            raise GoalError(f"goal.schedule[{k}]: unknown keys {sorted(extra)} (use frame, {', '.join(GOAL_KEYS)})")
        f = e["frame"]
        if isinstance(f, bool) or not isinstance(f, int) or f < 0:
            raise GoalError(f"goal.schedule[{k}].frame must be a non-negative integer, got {f!r}")
        entries.append((f, {key: _number(e[key], f"goal.schedule[{k}].{key}") for key in GOAL_KEYS if key in e}))
    entries.sort(key=lambda fe: fe[0])
    base = {key: _number(goal.get(key), f"goal.{key}") for key in GOAL_KEYS}
    if all(v is None for v in base.values()) and not any(any(v is not None for v in e.values()) for _, e in entries):
        return None
    face_movement = bool(goal.get("face_movement", True))
    guidance = goal_guidance(goal)
    cache: dict[tuple, GuidanceTarget | None] = {}

    def target_at(start: int) -> dict:
        vals = dict(base)
        for f, e in entries:
            if f <= start:
                vals = {**base, **e}
        return vals

    def schedule_fn(index: int, start: int):
        v = target_at(start)
        key = tuple(v[k] for k in GOAL_KEYS)
        if key not in cache:
            speed, direction, turn, facing = key
            if turn is not None and direction is not None:
                raise GoalError("goal.direction (absolute world yaw) and goal.turn (relative to the initial facing) "
                                "are exclusive: give one")
            if turn is not None:
                direction = heading_deg + turn
            move_dir = direction if direction is not None else heading_deg
            velocity = None if speed is None else speed * yaw_direction(move_dir)
            if facing is None and face_movement and direction is not None:
                facing = direction
            face = None if facing is None else yaw_direction(facing)
            cache[key] = None if velocity is None and face is None else GuidanceTarget.of(guidance, velocity, face)
        return cache[key]

    return schedule_fn


def goal_guidance(goal: Mapping) -> GuidanceSettings:
    """The :class:`GuidanceSettings` of a ``goal`` mapping: its keys named as the fields (``mode``,
    ``w_move``, ``w_facing``, ``horizontal``, ...); those it leaves out keep the defaults."""
    mode = str(goal.get("mode", GuidanceSettings.mode))
    if mode not in MODES:
        raise GoalError(f"goal.mode must be 'gradient' (docs/control.md, the release) or 'projection', got {mode!r}")
    return GuidanceSettings.pick(goal)
