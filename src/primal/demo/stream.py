"""Producer / player: segments are generated ahead of playback into a bounded frame buffer.

The producer runs :meth:`primal.rollout.generator.Rollout.segments` (the one rollout loop, as
``primal generate``) with a per-segment impulse callable and guidance schedule that read the
:class:`~primal.demo.controls.Snapshot` it takes right before each segment. It starts a segment
only when the frames still to play fall to ``ahead`` frames. A control change re-plans (``replan``,
the default): the producer drops the buffered frames after the first ``ahead`` and starts a new
``segments`` run from the first dropped frames, so the change shows after about one segment's
compute time instead of waiting for the frames already generated (without ``replan``: at most one
segment plus the buffer). A control that arrives while a segment is being generated cancels it
(between two denoising steps) when the buffer still holds enough frames to cover a fresh segment's
compute (``ahead`` frames): the producer then re-plans at once, from ``ahead`` frames on, instead
of first finishing a segment it would drop; re-planning starts each segment ``LEAD`` frames before
the buffer is down to ``ahead``, so those frames are nearly always there. The player pops one frame
per 1/30 s tick; when the buffer is empty the body holds its pose and the stats say that generation
is behind real time (with ``auto_k``, the producer lowers K until it keeps up).
"""
from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from primal.body.rotations import aa_to_mat, mat_to_aa
from primal.demo.controls import Controls, Snapshot, goal_of
from primal.motion.layout import FPS
from primal.rollout.generator import Rollout, RolloutError, Segment

ENDLESS = 10 ** 12  # frames asked of the rollout: it runs until stopped or reset
RECENT = 120        # segments kept for the stats
LEAD = 7            # re-planning: frames beyond ``ahead`` at which the next segment starts (half a segment),
                    # so that a control arriving while it is generated can always cut and re-plan at once


@dataclass
class Frame:
    """One played frame (numpy, Y-up world). ``events``: set on a segment's first frame only."""

    index: int               # timeline frame since the last reset
    segment: int
    epoch: int               # reset count
    transl: np.ndarray       # (3,)
    pose: np.ndarray         # (22, 3) axis-angle, root in the world
    joints: np.ndarray       # (22, 3)
    events: tuple[int, ...] = ()


class FrameBuffer:
    """Frames waiting to be played (thread-safe); ``clear`` drops them (reset)."""

    def __init__(self) -> None:
        self._frames: deque[Frame] = deque()
        self.cond = threading.Condition()

    def __len__(self) -> int:
        return len(self._frames)

    def extend(self, frames: list[Frame]) -> None:
        with self.cond:
            self._frames.extend(frames)
            self.cond.notify_all()

    def pop(self) -> Frame | None:
        with self.cond:
            f = self._frames.popleft() if self._frames else None
            self.cond.notify_all()
            return f

    def cut(self, keep: int, min_drop: int) -> list[Frame]:
        """Drop the frames after the first ``keep``, if that drops at least ``min_drop``; returns them
        (at once: the player may pop in between otherwise)."""
        with self.cond:
            if len(self._frames) - keep < min_drop:
                return []
            dropped = [self._frames.pop() for _ in range(len(self._frames) - keep)][::-1]
            self.cond.notify_all()
            return dropped

    def clear(self) -> None:
        with self.cond:
            self._frames.clear()
            self.cond.notify_all()


class Stats:
    """Recent segment compute times, K, buffer underflows (thread-safe enough for a display)."""

    def __init__(self) -> None:
        self.compute = deque(maxlen=RECENT)   # seconds per segment
        self.frames = deque(maxlen=RECENT)    # frames per segment
        self.k = deque(maxlen=RECENT)
        self.underflows = 0                   # player ticks without a frame
        self.played = 0
        self.behind = False                   # last segment slower than real time, or a recent stall
        self._last_stall = -math.inf
        self.error: str | None = None

    def segment(self, seconds: float, frames: int, k: int) -> None:
        self.compute.append(seconds)
        self.frames.append(frames)
        self.k.append(k)

    def stall(self, t: float) -> None:
        self.underflows += 1
        self._last_stall = t

    def real_time_factor(self, last: int = 5) -> float:
        """Seconds of motion per second of compute over the last segments (> 1: faster than real time)."""
        c, f = list(self.compute)[-last:], list(self.frames)[-last:]
        return (sum(f) / FPS) / max(sum(c), 1e-9) if c else math.inf

    def is_behind(self, now: float) -> bool:
        return self.real_time_factor(3) < 1.0 or now - self._last_stall < 1.0


def segment_frames(seg: Segment, epoch: int, events: tuple[int, ...], index: int, first_frame: int) -> list[Frame]:
    """Sequence 0 of a world segment -> played frames ``first_frame ..`` of segment ``index`` (the
    events ride on the first one)."""
    rot = seg.rotations[0]
    aa = mat_to_aa(rot) if rot.dim() == 4 else rot
    tr, aa, jo = (t.detach().cpu().numpy().astype(np.float32) for t in (seg.transl[0], aa, seg.joints[0]))
    return [Frame(first_frame + i, index, epoch, tr[i], aa[i], jo[i], events if i == 0 else ())
            for i in range(seg.num_frames)]


InitFn = Callable[[int], tuple[torch.Tensor, torch.Tensor, torch.Tensor]]  # epoch -> (transl, rotmats, betas)


class SegmentCancelled(Exception):
    """Raised between two denoising steps: a control came and the segment will be generated anew."""


class _Interruptible:
    """The rollout's model, asking ``cancel()`` before every forward (any other attribute is the model's)."""

    def __init__(self, model, cancel: Callable[[], bool]) -> None:
        self.__dict__.update(model=model, cancel=cancel)

    def __call__(self, *args, **kwargs):
        if self.cancel():
            raise SegmentCancelled
        return self.model(*args, **kwargs)

    def __getattr__(self, name: str):
        return getattr(self.__dict__["model"], name)


class Producer:
    """Generates segments ahead of the player. ``run`` loops until :meth:`stop`; :meth:`step` makes one.

    init_fn(epoch) -> (transl (1, H+1, 3), rotmats (1, H+1, 22, 3, 3), betas (1, K)) gives the
    initial state of every (re)start. ``ahead``: frames kept buffered when a control re-plans
    (``"auto"``: :meth:`ahead_frames`); the next segment starts at ``ahead`` frames left, or with
    ``replan`` at ``ahead`` + :data:`LEAD`.
    """

    def __init__(self, rollout: Rollout, controls: Controls, init_fn: InitFn, buffer: FrameBuffer | None = None,
                 stats: Stats | None = None, seed: int = 0, ahead: int | str = "auto", auto_k: bool = False,
                 min_k: int = 2, conditioner: Callable | None = None, replan: bool = True,
                 clock=time.perf_counter) -> None:
        self.rollout, self.controls, self.init_fn = rollout, controls, init_fn
        self.buffer = buffer or FrameBuffer()
        self.stats = stats or Stats()
        self.seed, self.ahead, self.auto_k, self.min_k = seed, ahead, auto_k, min_k
        self.conditioner, self.clock, self.replan = conditioner, clock, replan
        self.splices = 0  # re-plans so far
        self.cancels = 0  # segments cancelled by a control while they were generated
        self._resume: list[Frame] = []  # the frames a cancelled segment's successor starts from
        self._gen: torch.Generator | None = None
        self._frame0, self._keep_height, self._count = 0, False, 0
        self.epoch = -1
        self.betas: torch.Tensor | None = None
        self.recent: deque[tuple[Snapshot, Segment]] = deque(maxlen=4)  # for tests / inspection
        self.on_reset: list[Callable[[int, torch.Tensor], None]] = []    # (epoch, betas) after a restart
        self.on_segment: list[Callable[[Snapshot, Segment], None]] = []  # after each generated segment
        self._snap: Snapshot | None = None
        self._it = None
        self._reset = True
        self._stop = threading.Event()
        self.thread: threading.Thread | None = None

    # --- the callables the rollout evaluates per segment ----------------------------------------
    def _impulse(self, index: int):
        return self._snap.impulse

    def _guidance(self, index: int, start: int):
        from primal.rollout.goals import guidance_schedule

        schedule = guidance_schedule(goal_of(self._snap.settings, self.controls.weights), 0.0)
        return None if schedule is None else schedule(index, start)

    # --- control -------------------------------------------------------------------------------
    def reset(self) -> None:
        """Restart from a new initial state (the next ``init_fn`` epoch) at the next step."""
        self._reset = True
        with self.buffer.cond:
            self.buffer.cond.notify_all()

    def ahead_frames(self) -> int:
        """Frames that cover a fresh segment's compute: ``ahead``, or (``"auto"``) 1.2x the longest of
        the last 20 segments' compute times, in frames, plus one (a segment slower than that is a stall)."""
        if self.ahead != "auto":
            return int(self.ahead)
        c = list(self.stats.compute)[-20:]
        return 2 if not c else max(2, math.ceil(1.2 * max(c) * FPS) + 1)

    def _cancel(self) -> bool:
        """Asked before every denoising step: cancel the segment in the making for a pending control
        (``replan``) when the buffer can be cut where a re-plan would (``ahead`` frames on)."""
        if not (self.replan and self.controls.has_pending()) or self._reset:
            return False
        self._resume = self.buffer.cut(self.ahead_frames(), self.rollout.required_frames)
        return bool(self._resume)

    def _model(self, model, frame, index):
        """The per-segment model: the caller's ``conditioner`` applied, made interruptible."""
        model = self.conditioner(model, frame, index) if self.conditioner is not None else model
        return _Interruptible(model, self._cancel)

    def _start(self, transl, rot, betas, frame0: int, keep_height: bool) -> None:
        """A new ``Rollout.segments`` run from world frames (transl (1, H+1, 3), rot) at timeline frame ``frame0``."""
        if self._it is not None:
            self._it.close()
        self._it = self.rollout.segments(transl, rot, betas, ENDLESS, generator=self._gen, impulse=self._impulse,
                                         guidance_schedule=self._guidance, conditioner=self._model)
        self._frame0, self._keep_height = frame0, keep_height

    def _restart(self) -> None:
        self.epoch += 1
        transl, rot, betas = self.init_fn(self.epoch)
        self.betas = betas
        self.buffer.clear()
        self._gen = torch.Generator().manual_seed(self.seed + self.epoch)
        self._start(transl, rot, betas, 0, keep_height=False)
        self._count = 0
        self._reset = False
        self.stats.error = None
        for fn in self.on_reset:
            fn(self.epoch, betas)

    def _splice(self, keep: int) -> bool:
        """Re-plan: drop the buffered frames after the first ``keep`` and continue the rollout from the
        first two dropped ones (the next segment's seed is the first, exactly where playback will be)."""
        dropped = self.buffer.cut(keep, min_drop=self.rollout.required_frames)
        if not dropped:
            return False
        self._continue_from(dropped)
        self.splices += 1
        return True

    def _continue_from(self, dropped: list[Frame]) -> None:
        """A new rollout run seeded by the first ``required_frames`` of ``dropped`` (cut off the
        buffer; the first of them is the seed, where the new frames begin)."""
        n = self.rollout.required_frames
        self.controls.requeue([i for f in dropped for i in f.events])
        transl = torch.from_numpy(np.stack([f.transl for f in dropped[:n]]))[None]
        rot = aa_to_mat(torch.from_numpy(np.stack([f.pose for f in dropped[:n]])))[None]
        self.buffer.extend(dropped[:n - 2])  # a history longer than 1 frame: those frames still play
        self._start(transl, rot, self.betas, dropped[n - 2].index, keep_height=True)

    def step(self) -> list[Frame]:
        """Generate one segment now: after a pending reset from a new initial state, after a pending
        control (``replan``) from the frame playback reaches once the buffered ``ahead`` frames are
        shown; else continuing. Returns its frames."""
        if self._reset:
            self._restart()
        elif self.replan and self.controls.has_pending():
            self._splice(self.ahead_frames())
        snap = self.controls.snapshot(self._count)
        self.rollout.cfg.num_steps = snap.settings.num_steps
        self._snap = snap
        height = self.rollout.cfg.initial_height
        if self._keep_height:  # a spliced run continues the shown motion as it is (no floor re-fit)
            self.rollout.cfg.initial_height = None
        try:
            with torch.inference_mode():
                seg = next(self._it)
        except SegmentCancelled:  # the rollout run ended with it: continue from where the buffer was cut
            self._it = None
            self.controls.requeue(snap.events)
            self._continue_from(self._resume)
            self.cancels += 1
            return []
        finally:
            self.rollout.cfg.initial_height = height
        self.recent.append((snap, seg))
        for fn in self.on_segment:
            fn(snap, seg)
        self.stats.segment(seg.timing.total, seg.num_frames, snap.settings.num_steps)
        frames = segment_frames(seg, self.epoch, snap.events, self._count, self._frame0 + seg.start)
        self._count += 1
        if not self._reset:  # a reset during the step drops this epoch's frames
            self.buffer.extend(frames)
        if self.auto_k:
            self._adapt_k(snap.settings.num_steps)
        return frames

    def _adapt_k(self, k: int) -> None:
        """Lower K when the last two segments were slower than 0.9x real time (proportionally)."""
        rtf = self.stats.real_time_factor(2)
        if len(self.stats.compute) >= 2 and rtf < 0.9 and k > self.min_k:
            new = max(self.min_k, int(k * rtf * 0.8))
            if new < k and self.controls.settings.num_steps == k:
                self.controls.update(num_steps=new)
                self.controls.note("auto_k", {"from": k, "to": new, "real_time_factor": rtf})

    def _ready(self) -> bool:
        """Time for a segment: a reset, the buffer down to ``ahead`` frames, or a control to re-plan for."""
        if self._reset:
            return True
        if self.stats.error is not None:  # the rollout failed: wait for a reset
            return False
        keep = self.ahead_frames()
        return (len(self.buffer) <= keep + (LEAD if self.replan else 0)
                or (self.replan and self.controls.has_pending()
                    and len(self.buffer) >= keep + self.rollout.required_frames))

    def run(self) -> None:
        """Loop: wait until the buffer is down to ``ahead`` frames (or a reset), then generate."""
        try:
            while not self._stop.is_set():
                with self.buffer.cond:
                    self.buffer.cond.wait_for(lambda: self._stop.is_set() or self._ready(), timeout=0.05)
                if self._stop.is_set():
                    break
                if self._ready():
                    try:
                        self.step()
                    except RolloutError as e:  # shown on the page until the user resets
                        self.stats.error = str(e)
        finally:
            if self._it is not None:
                self._it.close()

    def start(self) -> "Producer":
        self.thread = threading.Thread(target=self.run, name="primal-demo-producer", daemon=True)
        self.thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        with self.buffer.cond:
            self.buffer.cond.notify_all()
        if self.thread is not None:
            self.thread.join(timeout=30)


class Player:
    """Plays one frame per tick at ``fps``: ``on_frame(frame)`` for each; holds the pose on underflow."""

    def __init__(self, buffer: FrameBuffer, controls: Controls, stats: Stats, fps: float = FPS,
                 clock=time.perf_counter) -> None:
        self.buffer, self.controls, self.stats, self.fps, self.clock = buffer, controls, stats, fps, clock
        self.on_frame: list[Callable[[Frame], None]] = []
        self.paused = False
        self.last: Frame | None = None
        self._stop = threading.Event()
        self.thread: threading.Thread | None = None

    def tick(self) -> Frame | None:
        """Play the next frame (None: paused, or nothing generated yet = a stall)."""
        if self.paused:
            return None
        f = self.buffer.pop()
        now = self.clock()
        if f is None:
            if self.last is not None:
                self.stats.stall(now)
            return None
        if f.events:
            self.controls.played(f.events, f.index, now)
        self.stats.played += 1
        self.last = f
        for fn in self.on_frame:
            fn(f)
        return f

    def run(self) -> None:
        dt = 1.0 / self.fps
        t_next = self.clock()
        while not self._stop.is_set():
            self.tick()
            t_next += dt
            wait = t_next - self.clock()
            if wait < -0.25:  # far behind (slow callbacks): resynchronise the clock
                t_next = self.clock()
            elif wait > 0:
                self._stop.wait(wait)

    def start(self) -> "Player":
        self.thread = threading.Thread(target=self.run, name="primal-demo-player", daemon=True)
        self.thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self.thread is not None:
            self.thread.join(timeout=5)
