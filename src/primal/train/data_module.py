"""Lightning data module over the prepared store's training split."""
from __future__ import annotations

import lightning as L
from torch.utils.data import DataLoader

from primal.data.dataset import WindowDataset, window_weights
from primal.data.store import MotionStore
from primal.train.sampling import StepBatchSampler


class WindowDataModule(L.LightningDataModule):
    """Random windows served step by step (resumable), sharded over ranks; ``window_factors``: how many
    times as often the windows that start moving, walk slowly and steadily, or speed up are drawn
    (:func:`window_weights`'s ``start``, ``slow_walk`` and ``speed_up``; none or all 1: uniform), judged at
    the window's seed, its state ``seed_index``."""

    def __init__(self, store_dir: str, horizon: int, batch_size: int, max_steps: int,
                 seed: int = 0, num_workers: int = 0, window_factors: dict[str, float] | None = None,
                 seed_index: int = 0) -> None:
        super().__init__()
        self.store_dir, self.horizon, self.batch_size = store_dir, horizon, batch_size
        self.max_steps, self.seed, self.num_workers = max_steps, seed, num_workers
        self.window_factors = {k: float(v) for k, v in (window_factors or {}).items()}
        self.seed_index = seed_index

    def train_dataloader(self) -> DataLoader:
        trainer = self.trainer
        store = MotionStore(f"{self.store_dir}/train")
        uniform = all(v == 1.0 for v in self.window_factors.values())
        weights = None if uniform else window_weights(store, self.horizon + 1, **self.window_factors,
                                                     seed_index=self.seed_index)
        ds = WindowDataset(store, self.horizon, self.seed, weights=weights)
        sampler = StepBatchSampler(self.batch_size, self.max_steps, lambda: trainer.global_step,
                                   trainer.global_rank, trainer.world_size)
        return DataLoader(ds, batch_sampler=sampler, num_workers=self.num_workers,
                          persistent_workers=False)
