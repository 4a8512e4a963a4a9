"""Random training windows from the prepared store, and their batched canonicalization."""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from primal.body.models import BodyModel
from primal.body.rotations import aa_to_mat
from primal.data.pace_changes import horizontal_speeds
from primal.data.store import MotionStore
from primal.motion.layout import FPS, LAYOUT, StateLayout
from primal.motion.states import make_windows


class WindowDataset(Dataset):
    """Random windows of ``horizon + 1`` consecutive frames (world params + betas): uniformly, or in
    proportion to ``weights`` (one per window, in store order: :func:`window_weights`).

    Item ``i`` depends only on (seed, i), so the data are deterministic under a seed whatever
    the number of loader workers. ``length`` sets the epoch size (default: the number of windows).
    """

    def __init__(self, store: MotionStore, horizon: int = 15, seed: int = 0, length: int | None = None,
                 weights: np.ndarray | None = None) -> None:
        self.store, self.window, self.seed = store, horizon + 1, seed
        counts = np.clip(store.lengths - self.window + 1, 0, None)
        if counts.sum() == 0:
            raise ValueError(f"{store.root}: no sequence has {self.window} frames")
        self.cum = np.cumsum(counts)
        self.length = int(length or self.cum[-1])
        if weights is not None and len(weights) != self.cum[-1]:
            raise ValueError(f"{store.root}: {len(weights)} window weights for {self.cum[-1]} windows")
        self.cdf = None if weights is None else np.cumsum(weights) / np.sum(weights)

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, idx: int) -> dict[str, torch.Tensor]:
        rng = np.random.default_rng((self.seed, idx))
        if self.cdf is None:
            k = int(rng.integers(self.cum[-1]))
        else:
            k = min(int(np.searchsorted(self.cdf, rng.random(), side="right")), int(self.cum[-1]) - 1)
        s = int(np.searchsorted(self.cum, k, side="right"))
        start = int(self.store.offsets[s]) + k - (int(self.cum[s - 1]) if s else 0)
        sl = slice(start, start + self.window)
        return {"transl": torch.from_numpy(np.array(self.store.transl[sl])),
                "pose": torch.from_numpy(np.array(self.store.pose[sl])),
                "betas": torch.from_numpy(np.array(self.store.betas[s]))}


SLOW_WALK = (0.3, 0.9)  # m/s: the paces of the slow walks that ``slow_walk`` draws more often
SPEED_UP = 0.3          # a window speeds up when its first frames are this much faster than the steps before it


def window_weights(store: MotionStore, window: int, start: float = 1.0, slow_walk: float = 1.0,
                   speed_up: float = 1.0, speed: float = 0.2, frames: int = 14, steady: float = 0.15,
                   seed_index: int = 0) -> np.ndarray:
    """Per window of ``window`` frames (:class:`WindowDataset`'s order): ``start`` for the windows that start
    moving, ``slow_walk`` for those of a steady slow walk, ``speed_up`` for those that speed up from a slow
    walk, 1 for the others. Over the ``frames`` frame steps before a window's seed (its frame ``seed_index``:
    the first, unless the model has a history) and the ``frames`` after it (their mean horizontal root
    speeds, m/s): a window starts moving when the first is below
    ``speed`` and the second at least that, the rare branch of a standing seed that a converged denoiser loses
    (docs/diffusion.md#on-the-33-h-corpus-skating-or-starting); it walks slowly and steadily when the first
    lies in ``SLOW_WALK`` and the second within ``steady`` of it; it speeds up when the first lies in
    [``speed``, ``SLOW_WALK[1]``) and the second is ``SPEED_UP`` faster, the rest of a start
    (docs/diffusion.md#starts-that-never-get-going). Most slow frames of the synthetic corpus speed up or slow
    down (its starts and stops pass through them), so one frame reads as "about to change pace"
    (docs/diffusion.md#slow-walks)."""
    for name, factor in (("start_windows", start), ("slow_walk_windows", slow_walk), ("speed_up_windows", speed_up)):
        if not factor > 0:
            raise ValueError(f"train.{name} must be positive, got {factor}")
    out = []
    for o, n in zip(store.offsets, store.lengths):
        count = max(int(n) - window + 1, 0)
        w = np.ones(count)
        v = horizontal_speeds(store.transl[o:o + n], FPS)
        c = np.concatenate([[0.0], np.cumsum(v)])
        f = np.arange(max(frames, seed_index), count + seed_index)  # the windows' seed frames
        f = f[f + frames <= len(v)]
        before, after = (c[f] - c[f - frames]) / frames, (c[f + frames] - c[f]) / frames
        k = f - seed_index  # their windows
        w[k[(before < speed) & (after >= speed)]] = start
        slow = (before >= SLOW_WALK[0]) & (before < SLOW_WALK[1])
        w[k[slow & (np.abs(after - before) <= steady * before)]] = slow_walk
        rising = (before >= speed) & (before < SLOW_WALK[1]) & (after > (1 + SPEED_UP) * before)
        w[k[rising]] = speed_up
        out.append(w)
    return np.concatenate(out)


def canonical_batch(batch: dict[str, torch.Tensor], body: BodyModel, shape_noise: float = 0.0,
                    generator: torch.Generator | None = None, layout: StateLayout = LAYOUT,
                    vel_scale: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Collated world windows -> canonical states (B, N, 267) and the (noised) betas (B, 16).

    Shape noise N(0, shape_noise^2) is added to the betas before FK, so joints match the shape.
    """
    betas = batch["betas"]
    if shape_noise > 0:
        noise = torch.randn(betas.shape, generator=generator, device="cpu").to(betas)
        betas = betas + shape_noise * noise
    states = make_windows(body, betas, batch["transl"], aa_to_mat(batch["pose"]), layout, vel_scale)
    return states, betas


def window_statistics(store: MotionStore, horizon: int, body: BodyModel, shape_noise: float = 0.0,
                      vel_scale: float = 1.0, num_windows: int = 8192, seed: int = 0,
                      batch_size: int = 256) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-channel mean and std (D,) of the canonical states of ``num_windows`` random training
    windows, built exactly as training builds them (shape noise included); deterministic for a seed."""
    from torch.utils.data import default_collate

    from primal.motion.normalization import running_statistics

    ds = WindowDataset(store, horizon, seed, length=num_windows)
    g = torch.Generator().manual_seed(seed)

    def batches():
        for i in range(0, num_windows, batch_size):
            items = default_collate([ds[k] for k in range(i, min(i + batch_size, num_windows))])
            yield canonical_batch(items, body, shape_noise, g, vel_scale=vel_scale)[0]
    return running_statistics(batches())
