"""Load motion files: read + check + Y-up + resample, one file or many (raise or skip-and-report)."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Iterator

from primal.data.errors import MotionFileError
from primal.data.clip import Motion
from primal.data.readers import read_motion
from primal.data.resample import resample
from primal.motion.layout import FPS

MOTION_SUFFIXES = (".npz", ".smpl", ".bvh")
# Default: 2 frames, the least that defines a velocity (a rollout seed is 2 frames). Callers that
# cut training windows pass their window length (16) so short clips are rejected up front.
MIN_FRAMES = 2


def load_motion(path: str | Path, body: Any, fps: float | None = FPS, min_frames: int = MIN_FRAMES) -> Motion:
    """One file -> Y-up ``Motion`` at ``fps`` (None keeps the source rate).

    ``body``: a ``BodyModel`` or a callable betas -> P(beta), used for the Z-up -> Y-up conversion.
    Raises ``MotionFileError`` ("<path>: <reason>") for anything unusable, including clips with
    fewer than ``min_frames`` frames after resampling.
    """
    motion = read_motion(path, body)
    if motion.num_frames < 2:
        raise MotionFileError(path, f"only {motion.num_frames} frame (need at least 2)")
    if fps is not None:
        motion = resample(motion, fps)
    if motion.num_frames < min_frames:
        raise MotionFileError(path, f"too short: {motion.num_frames} frames at {motion.fps:g} fps "
                                    f"(minimum {min_frames})")
    return motion


def iter_motion_files(root: str | Path) -> Iterator[Path]:
    """``*.npz``, ``*.smpl`` and ``*.bvh`` files under ``root`` (recursive), sorted; ``root`` may be one file."""
    root = Path(root)
    if root.is_file():
        yield root
        return
    if not root.is_dir():
        raise MotionFileError(root, "no such file or directory")
    yield from sorted(p for p in root.rglob("*") if p.is_file() and p.suffix.lower() in MOTION_SUFFIXES)


def load_many(paths: Iterable[str | Path], body: Any, on_error: str = "raise", fps: float | None = FPS,
              min_frames: int = MIN_FRAMES) -> tuple[list[Motion], list[tuple[str, str]]]:
    """Load several files -> (motions, rejected [(path, reason)]).

    ``on_error='raise'`` stops at the first bad file; ``'skip'`` records it in ``rejected`` and goes on.
    """
    if on_error not in ("raise", "skip"):
        raise ValueError(f"on_error must be 'raise' or 'skip', not {on_error!r}")
    motions: list[Motion] = []
    rejected: list[tuple[str, str]] = []
    for path in paths:
        try:
            motions.append(load_motion(path, body, fps=fps, min_frames=min_frames))
        except MotionFileError as e:
            if on_error == "raise":
                raise
            rejected.append((e.path, e.reason))
    return motions, rejected
