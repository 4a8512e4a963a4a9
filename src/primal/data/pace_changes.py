"""How a corpus changes pace: per band of walking speed, the share of its frames that keep their pace over the
next half second and those that speed up or slow down (the data report's "pace" table). A one-frame model
continues a frame as the corpus continues frames like it: where most frames of a pace are on their way to
another one, it will not hold that pace (docs/diffusion.md#slow-walks)."""
from __future__ import annotations

import numpy as np

PACE_BANDS = ((0.3, 0.8), (0.8, 1.2), (1.2, 2.0), (2.0, float("inf")))   # m/s: slow, middle, brisk walks; runs
STEADY = 0.15   # a frame keeps its pace when the mean speed of the next half second is within this share of its own
HALF_S = 15     # frames: the half second of the mean speeds at 30 fps


def horizontal_speeds(transl: np.ndarray, fps: float) -> np.ndarray:
    """Root translations (T, 3), Y up -> (T - 1,) horizontal speeds (m/s), step t -> t + 1."""
    return np.linalg.norm(np.diff(np.asarray(transl, np.float64)[:, [0, 2]], axis=0), axis=1) * fps


def pace_changes(transl: list[np.ndarray], fps: float) -> list[dict]:
    """Root translations (each (T, 3), Y up) -> per ``PACE_BANDS`` band: its frames (the mean horizontal speed of
    the half second around each), and the shares of them that keep their pace, speed up or slow down."""
    n = max(int(round(fps / 2)), 1)
    now, later = [], []
    for tr in transl:
        v = horizontal_speeds(tr, fps)
        if len(v) < 2 * n:
            continue
        mean = np.convolve(v, np.ones(n) / n, mode="valid")       # mean[i]: steps i .. i + n - 1
        now.append(mean[:-n])
        later.append(mean[n:])
    now = np.concatenate(now) if now else np.zeros(0)
    later = np.concatenate(later) if later else np.zeros(0)
    out = []
    for lo, hi in PACE_BANDS:
        m = (now >= lo) & (now < hi)
        r = later[m] / now[m]
        k = int(m.sum())
        share = lambda x: round(float(x.mean()), 4) if k else None  # noqa: E731
        out.append({"speeds": [lo, hi], "frames": k, "steady": share(np.abs(r - 1) <= STEADY),
                    "speeding_up": share(r > 1 + STEADY), "slowing_down": share(r < 1 - STEADY)})
    return out


def band_label(lo: float, hi: float | None) -> str:
    """A band of speeds in a table (m/s); an open one (``hi`` None or inf) as ">= lo"."""
    return f">= {lo:.1f}" if hi is None or not np.isfinite(hi) else f"{lo:.1f}-{hi:.1f}"


def pace_lines(bands: list[dict]) -> list[str]:
    """The Markdown table of :func:`pace_changes`."""
    pct = lambda x: "—" if x is None else f"{x:.0%}"  # noqa: E731
    lines = ["| speed (m/s) | frames | keep their pace | speed up | slow down |", "|---|---:|---:|---:|---:|"]
    return lines + [f"| {band_label(*b['speeds'])} | {b['frames']} | {pct(b['steady'])} | {pct(b['speeding_up'])} | "
                    f"{pct(b['slowing_down'])} |" for b in bands]
