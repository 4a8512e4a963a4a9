"""Record what the demo showed: an AMASS-layout npz (:func:`primal.io.export.write_amass_npz`)
plus a companion ``.json`` with the control events and the recorded frame each reached the screen."""
from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import torch

from primal.demo.controls import ControlEvent
from primal.demo.stream import Frame
from primal.io.export import write_amass_npz
from primal.io_utils import write_json
from primal.motion.layout import FPS

MAX_FRAMES = 30 * 60 * 30  # 30 min at 30 fps (~30 MB); recording stops there


class Recorder:
    """Collects played frames while ``active``; :meth:`save` writes them atomically.

    Hook it up with ``player.on_frame.append(rec.frame)`` and ``controls.listeners.append(rec.event)``.
    """

    def __init__(self, body, max_frames: int = MAX_FRAMES) -> None:
        self.body, self.max_frames = body, max_frames
        self.active = False
        self.betas: torch.Tensor | None = None
        self._lock = threading.Lock()
        self._frames: list[Frame] = []
        self._events: list[dict] = []
        self._pending: dict[int, dict] = {}  # event id -> its json entry, until it is played

    def __len__(self) -> int:
        return len(self._frames)

    def start(self, betas: torch.Tensor) -> None:
        with self._lock:
            self._frames, self._events, self._pending = [], [], {}
            self.betas = betas.detach().cpu().reshape(-1)
            self.active = True

    def stop(self) -> None:
        self.active = False

    def frame(self, f: Frame) -> None:
        if not self.active:
            return
        with self._lock:
            if len(self._frames) >= self.max_frames:
                self.active = False
                return
            for i in f.events:
                entry = self._pending.pop(i, None)
                if entry is not None:
                    entry["played_frame"] = len(self._frames)
            self._frames.append(f)

    def event(self, ev: ControlEvent) -> None:
        if not self.active:
            return
        with self._lock:
            entry = {"id": ev.id, "kind": ev.kind, "value": ev.value, "frame": len(self._frames),
                     "played_frame": None}
            self._events.append(entry)
            self._pending[ev.id] = entry

    def save(self, path: str | Path, meta: dict | None = None) -> Path:
        """Write ``path`` (npz) and ``path.with_suffix('.json')``; raises ValueError when nothing was recorded.

        ``frame``: recorded frame at the time of the action; ``played_frame``: the first recorded
        frame generated with it (null: not shown before the recording ended).
        """
        with self._lock:
            frames, events = list(self._frames), [dict(e) for e in self._events]
        if not frames:
            raise ValueError(f"{path}: nothing recorded yet (press Record, let the body move, then Save)")
        path = Path(path)
        transl = np.stack([f.transl for f in frames])
        pose = np.stack([f.pose for f in frames])
        joints = np.stack([f.joints for f in frames])
        info = {"generator": "primal demo", "frames": len(frames), "resets": sorted({f.epoch for f in frames}),
                **(meta or {})}
        write_amass_npz(path, transl, pose, self.betas, self.body, joints=joints, fps=FPS, meta=info)
        write_json(path.with_suffix(".json"), {**info, "npz": path.name, "fps": FPS, "events": events,
                                               "segments": [[i, f.segment] for i, f in enumerate(frames)
                                                            if i == 0 or f.segment != frames[i - 1].segment]})
        return path
