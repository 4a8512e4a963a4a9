"""Lightning data module over the prepared store's training split."""
from __future__ import annotations

import lightning as L
from torch.utils.data import DataLoader

from primal.data.dataset import WindowDataset
from primal.data.store import MotionStore
from primal.train.sampling import EpochSampler


class WindowDataModule(L.LightningDataModule):
    """Random windows, ``steps_per_epoch * batch_size`` per epoch, sharded over ranks."""

    def __init__(self, store_dir: str, horizon: int, batch_size: int, steps_per_epoch: int,
                 seed: int = 0, num_workers: int = 0) -> None:
        super().__init__()
        self.store_dir, self.horizon, self.batch_size = store_dir, horizon, batch_size
        self.steps_per_epoch, self.seed, self.num_workers = steps_per_epoch, seed, num_workers

    def train_dataloader(self) -> DataLoader:
        world = self.trainer.world_size if self.trainer else 1
        rank = self.trainer.global_rank if self.trainer else 0
        length = self.steps_per_epoch * self.batch_size * world
        ds = WindowDataset(MotionStore(f"{self.store_dir}/train"), self.horizon, self.seed, length)
        sampler = EpochSampler(length, rank, world)
        return DataLoader(ds, batch_size=self.batch_size, sampler=sampler, num_workers=self.num_workers,
                          drop_last=True, persistent_workers=self.num_workers > 0)
