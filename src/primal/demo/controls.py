"""Live controls of the demo: thread-safe settings, snapshotted once per generated segment.

Every user action is a :class:`ControlEvent` (time of the call, kind, value). The producer takes a
:class:`Snapshot` right before it generates a segment, so a change applies from the next generated
segment; the snapshot lists the events it is the first to reflect, and the player stamps them with
the first played frame of that segment (the control-to-motion latency).
"""
from __future__ import annotations

import itertools
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

from primal.rollout.impulses import Impulse
from primal.rollout.settings import GuidanceSettings

MAX_EVENTS = 1000  # events kept for the latency statistics (older ones are dropped)


@dataclass
class ControlEvent:
    """One user action; ``segment``/``frame``/``t_played`` are filled when it first reaches the screen."""

    id: int
    kind: str
    value: Any
    t: float                       # clock() of the call
    segment: int | None = None     # first generated segment reflecting it
    frame: int | None = None       # first played frame reflecting it (timeline index)
    t_played: float | None = None  # clock() when that frame was played

    @property
    def latency(self) -> float | None:
        return None if self.t_played is None else self.t_played - self.t


@dataclass(frozen=True)
class Settings:
    """The steering state: ``steer`` off = free motion (no guidance)."""

    steer: bool = False
    speed: float = 1.0               # m/s
    direction: float = 0.0           # world yaw in degrees about +y (0 = +z, 90 = +x)
    face_movement: bool = True
    facing: float = 0.0              # world yaw (degrees) when not facing the movement
    num_steps: int = 10              # K


@dataclass(frozen=True)
class Snapshot:
    """What one segment is generated with."""

    settings: Settings
    impulse: Impulse | None
    events: tuple[int, ...] = ()     # ids of the events this segment is the first to reflect


GoalWeights = GuidanceSettings  # the CBG settings of the goals (conf/demo.yaml ``goal``: mode, w_move, w_facing)


class Controls:
    """The user's settings; every setter is safe to call from any thread (GUI callbacks)."""

    def __init__(self, impulses: Mapping[str, Impulse], settings: Settings | None = None,
                 weights: GoalWeights | None = None, max_steps: int = 1000,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.impulses = dict(impulses)
        self.weights = weights or GoalWeights()
        self.max_steps = max_steps
        self.clock = clock
        self._settings = settings or Settings()
        self._lock = threading.Lock()
        self._ids = itertools.count()
        self._kicks: deque[tuple[int, Impulse]] = deque()
        self._pending: list[int] = []
        self.events: deque[ControlEvent] = deque(maxlen=MAX_EVENTS)
        self._by_id: dict[int, ControlEvent] = {}
        self.listeners: list[Callable[[ControlEvent], None]] = []  # e.g. the recorder

    @property
    def settings(self) -> Settings:
        return self._settings

    def _event(self, kind: str, value: Any, pending: bool = True) -> ControlEvent:
        ev = ControlEvent(next(self._ids), kind, value, self.clock())
        if len(self.events) == self.events.maxlen:
            self._by_id.pop(self.events[0].id, None)
        self.events.append(ev)
        self._by_id[ev.id] = ev
        if pending:
            self._pending.append(ev.id)
        return ev

    def _notify(self, ev: ControlEvent) -> ControlEvent:
        for fn in self.listeners:
            fn(ev)
        return ev

    def update(self, **changes) -> ControlEvent:
        """Change settings (fields of :class:`Settings`); applies from the next generated segment."""
        unknown = set(changes) - set(Settings.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown control settings {sorted(unknown)}")
        if "num_steps" in changes:
            k = int(changes["num_steps"])
            if not 1 <= k <= self.max_steps:
                raise ValueError(f"num_steps must be in 1..{self.max_steps}, got {k}")
            changes["num_steps"] = k
        for key in ("speed", "direction", "facing"):
            if key in changes and not math.isfinite(float(changes[key])):
                raise ValueError(f"{key} must be finite, got {changes[key]!r}")
        with self._lock:
            self._settings = replace(self._settings, **changes)
            ev = self._event("settings", dict(changes))
        return self._notify(ev)

    def kick(self, name: str) -> ControlEvent:
        """Queue the impulse ``name`` for the next generated segment (one impulse per segment)."""
        if name not in self.impulses:
            raise KeyError(f"unknown impulse {name!r}; known: {', '.join(sorted(self.impulses))}")
        with self._lock:
            ev = self._event("impulse", name, pending=False)
            self._kicks.append((ev.id, self.impulses[name]))
        return self._notify(ev)

    def note(self, kind: str, value: Any = None) -> ControlEvent:
        """Log an action that is not a rollout setting (pause, reset, record); not latency-tracked."""
        with self._lock:
            ev = self._event(kind, value, pending=False)
        return self._notify(ev)

    def has_pending(self) -> bool:
        """Whether a change or an impulse waits for its first segment."""
        with self._lock:
            return bool(self._pending or self._kicks)

    def requeue(self, ids) -> None:
        """Events whose segment was dropped before it played (a re-plan): they wait again."""
        with self._lock:
            for i in reversed(list(ids)):
                ev = self._by_id.get(i)
                if ev is None:
                    continue
                ev.segment = None
                if ev.kind == "impulse":
                    self._kicks.appendleft((i, self.impulses[ev.value]))
                else:
                    self._pending.insert(0, i)

    def snapshot(self, segment: int) -> Snapshot:
        """Settings and the next queued impulse for generating ``segment``; marks the events it reflects."""
        with self._lock:
            ids = list(self._pending)
            self._pending.clear()
            impulse = None
            if self._kicks:
                kid, impulse = self._kicks.popleft()
                ids.append(kid)
            for i in ids:
                if i in self._by_id:
                    self._by_id[i].segment = segment
            return Snapshot(self._settings, impulse, tuple(ids))

    def played(self, ids: tuple[int, ...], frame: int, t: float | None = None) -> None:
        """The player showed the first frame (``frame``) of a segment that reflects events ``ids``."""
        t = self.clock() if t is None else t
        with self._lock:
            for i in ids:
                ev = self._by_id.get(i)
                if ev is not None and ev.t_played is None:
                    ev.frame, ev.t_played = frame, t

    def latencies(self) -> list[float]:
        """Control-to-motion latencies (s) of the recent events that reached the screen."""
        with self._lock:
            return [ev.latency for ev in self.events if ev.latency is not None]

    def event(self, i: int) -> ControlEvent | None:
        with self._lock:
            return self._by_id.get(i)


def goal_of(settings: Settings, weights: GoalWeights) -> dict:
    """The ``goal`` mapping of ``primal generate`` (conf/generate.yaml) for these settings."""
    if not settings.steer:
        return {}
    return {"speed": settings.speed, "direction": settings.direction,
            "facing": None if settings.face_movement else settings.facing,
            "face_movement": settings.face_movement, **weights.as_dict()}
