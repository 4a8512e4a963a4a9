"""Load motion files: read + check + Y-up + resample, one file or many (raise or skip-and-report)."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

from primal.data.errors import MotionFileError
from primal.data.clip import Motion
from primal.data.readers import read_motion
from primal.data.resample import resample
from primal.motion.layout import FPS

MOTION_SUFFIXES = (".npz", ".smpl", ".bvh")
# The one minimum clip length of the stores that training reads (prepare, prepare_actions): one
# training window, data.horizon (15) + 1 frames (primal.data.dataset); a clip of exactly one window is
# accepted. A clip read to seed a rollout needs SEED_FRAMES, the least that defines a velocity.
MIN_CLIP_FRAMES = 16
SEED_FRAMES = 2


def load_motion(path: str | Path, body: Any, fps: float | None = FPS, min_frames: int = SEED_FRAMES,
                joint_map: Sequence[str] | None = None) -> Motion:
    """One file -> Y-up ``Motion`` at ``fps`` (None keeps the source rate).

    ``body``: a ``BodyModel`` or a callable betas -> P(beta), used for the Z-up -> Y-up conversion;
    ``joint_map``: how a BVH skeleton maps onto SMPL-X (:func:`primal.data.bvh.read_joint_map`).
    Raises ``MotionFileError`` ("<path>: <reason>") for anything unusable, including clips with
    fewer than ``min_frames`` frames after resampling.
    """
    check_entry(Path(path))
    motion = read_motion(path, body, joint_map)
    if motion.num_frames < 2:
        raise MotionFileError(path, f"only {motion.num_frames} frame (need at least 2)")
    if fps is not None:
        motion = resample(motion, fps)
    if motion.num_frames < min_frames:
        raise MotionFileError(path, f"too short: {motion.num_frames} frames at {motion.fps:g} fps "
                                    f"(minimum {min_frames})")
    return motion


def iter_motion_files(root: str | Path) -> Iterator[Path]:
    """Every entry named ``*.npz``, ``*.smpl`` or ``*.bvh`` under ``root`` (recursive), sorted; ``root``
    may be one file. Directories, links and devices of those names are yielded too, and so is a folder
    that cannot be listed, so that each gets its reason from :func:`load_motion` like any bad file."""
    root = Path(root)
    if root.is_file():
        yield root
        return
    if not root.is_dir():
        raise MotionFileError(root, "no such file or directory")
    found: list[Path] = []
    for folder, dirs, files in os.walk(root, onerror=lambda e: found.append(Path(e.filename))):
        found += [Path(folder) / n for n in dirs + files if Path(n).suffix.lower() in MOTION_SUFFIXES]
    yield from sorted(found)


def check_entry(path: Path) -> None:
    """A regular, readable file, or ``MotionFileError`` saying what the entry is instead."""
    if path.is_symlink() and not path.exists():
        raise MotionFileError(path, f"broken symbolic link (to {os.readlink(path)})")
    if not path.exists():
        raise MotionFileError(path, "no such file")
    if path.is_dir():
        kind = "a directory" if os.access(path, os.R_OK | os.X_OK) else "a directory that cannot be read"
        raise MotionFileError(path, f"not a regular file: {kind}")
    if not path.is_file():
        kind = "a device" if path.is_char_device() or path.is_block_device() else "a pipe or socket"
        raise MotionFileError(path, f"not a regular file: {kind}{' (through a link)' if path.is_symlink() else ''}")
    if not os.access(path, os.R_OK):
        raise MotionFileError(path, "unreadable: permission denied")


def load_many(paths: Iterable[str | Path], body: Any, on_error: str = "raise", fps: float | None = FPS,
              min_frames: int = SEED_FRAMES, joint_map: Sequence[str] | None = None,
              ) -> tuple[list[Motion], list[tuple[str, str]]]:
    """Load several files -> (motions, rejected [(path, reason)]).

    ``on_error='raise'`` stops at the first bad file; ``'skip'`` records it in ``rejected`` and goes on.
    """
    if on_error not in ("raise", "skip"):
        raise ValueError(f"on_error must be 'raise' or 'skip', not {on_error!r}")
    motions: list[Motion] = []
    rejected: list[tuple[str, str]] = []
    for path in paths:
        try:
            motions.append(load_motion(path, body, fps, min_frames, joint_map))
        except MotionFileError as e:
            if on_error == "raise":
                raise
            rejected.append((e.path, e.reason))
    return motions, rejected
