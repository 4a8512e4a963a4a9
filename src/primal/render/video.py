"""H.264 MP4 writing through imageio-ffmpeg's bundled ffmpeg: frames streamed, atomic result."""
from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np

from primal.io_utils import atomic_path


@contextmanager
def mp4_writer(path: str | Path, width: int, height: int, fps: float, crf: int = 20,
               preset: str = "veryfast") -> Iterator:
    """Yield ``write(frame)`` taking (height, width, 3) uint8 RGB frames; on success the MP4
    (libx264, yuv420p, +faststart) appears at ``path``; on any error nothing is left there."""
    import imageio_ffmpeg

    if width % 2 or height % 2:
        raise ValueError(f"H.264 yuv420p needs even frame sizes, got {width}x{height}")
    with atomic_path(path) as tmp:
        gen = imageio_ffmpeg.write_frames(
            str(tmp), (width, height), pix_fmt_in="rgb24", pix_fmt_out="yuv420p", fps=float(fps),
            codec="libx264", quality=None, macro_block_size=1, ffmpeg_log_level="error",
            output_params=["-preset", preset, "-crf", str(crf), "-movflags", "+faststart"])
        gen.send(None)

        def write(frame: np.ndarray) -> None:
            if frame.shape != (height, width, 3) or frame.dtype != np.uint8:
                raise ValueError(f"frame must be ({height}, {width}, 3) uint8, got {frame.shape} {frame.dtype}")
            gen.send(np.ascontiguousarray(frame))

        try:
            yield write
        finally:
            gen.close()  # flushes and waits for ffmpeg; on an error atomic_path drops the temp file


def read_video_info(path: str | Path) -> dict:
    """``{"frames", "width", "height", "fps"}`` of a video, counting decoded frames (imageio-ffmpeg)."""
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    n = sum(1 for _ in reader)
    w, h = meta["size"]
    return {"frames": n, "width": int(w), "height": int(h), "fps": float(meta["fps"]), "codec": meta.get("codec")}
