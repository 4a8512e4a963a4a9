"""The one error type for unusable motion files: a one-line "<path>: <reason>" message."""
from __future__ import annotations

from pathlib import Path


class MotionFileError(ValueError):
    """A motion file that cannot be used; ``path`` and ``reason`` are kept as attributes."""

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = str(path)
        self.reason = " ".join(str(reason).split())  # always one line
        super().__init__(f"{self.path}: {self.reason}")
