"""Fakes for the study tests: a pair renderer that writes a real (tiny) H.264 MP4, fake motions."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from primal.data.clip import Motion
from primal.io_utils import atomic_path


def write_pair_video(left: Motion, right: Motion, out_path, settings=None, labels=("A", "B"), progress=True) -> Path:
    """The ``primal.render.render_pair`` contract with solid colours: 8 frames of 64x32, H.264 yuv420p."""
    import imageio_ffmpeg

    out_path = Path(out_path)
    seed = int(abs(float(left.transl.sum()) * 1000 + float(right.transl.sum()))) % 200
    with atomic_path(out_path) as tmp:
        w = imageio_ffmpeg.write_frames(str(tmp), (64, 32), fps=8, codec="libx264", pix_fmt_out="yuv420p",
                                        macro_block_size=16, output_params=["-f", "mp4"])
        w.send(None)
        for k in range(8):
            frame = np.zeros((32, 64, 3), np.uint8)
            frame[:, :32] = (seed, 40 + 20 * k, 90)
            frame[:, 32:] = (200 - seed, 90, 40 + 20 * k)
            w.send(frame.tobytes())
        w.close()
    return out_path


def fake_motion(seed: int, frames: int = 10) -> Motion:
    rng = np.random.default_rng(seed)
    return Motion(transl=rng.normal(0, 1, (frames, 3)).astype(np.float32),
                  root_orient=rng.normal(0, 0.1, (frames, 3)).astype(np.float32),
                  body_pose=rng.normal(0, 0.1, (frames, 21, 3)).astype(np.float32),
                  betas=np.zeros(16, np.float32), fps=30.0)
