"""Training windows of the few-shot labelled data (docs/adaptation.md#training).

The paper cuts the labelled clips into NON-overlapping 16-frame windows; each training item is
one of them drawn at random, with its label index. Items depend only on (seed, index), so batches
after a resume are those of an unbroken run (:class:`primal.train.sampling.StepBatchSampler`).
"""
from __future__ import annotations

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from primal.data.store import MotionStore
from primal.train.sampling import StepBatchSampler


class LabelledWindowDataset(Dataset):
    """Random non-overlapping windows of ``horizon + 1`` frames of a labelled store split, with
    ``label`` = the index of the sequence's label (its ``subset``) in ``labels``."""

    def __init__(self, store: MotionStore, labels: list[str], horizon: int = 15, seed: int = 0) -> None:
        self.store, self.window, self.seed, self.labels = store, horizon + 1, seed, list(labels)
        unknown = sorted(set(store.meta["subsets"]) - set(self.labels))
        if unknown:
            raise ValueError(f"{store.root}: labels {unknown} are not among the adaptor's {self.labels}")
        self.windows = [(int(store.offsets[s]) + k * self.window, self.labels.index(store.meta["subsets"][s]), s)
                        for s, n in enumerate(store.lengths) for k in range(int(n) // self.window)]
        if not self.windows:
            raise ValueError(f"{store.root}: no labelled clip has {self.window} frames")

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, idx: int) -> dict[str, torch.Tensor]:
        start, label, s = self.windows[int(np.random.default_rng((self.seed, idx)).integers(len(self.windows)))]
        sl = slice(start, start + self.window)
        return {"transl": torch.from_numpy(np.array(self.store.transl[sl])),
                "pose": torch.from_numpy(np.array(self.store.pose[sl])),
                "betas": torch.from_numpy(np.array(self.store.betas[s])),
                "label": torch.tensor(label)}


class LabelledWindowDataModule(L.LightningDataModule):
    def __init__(self, store_dir: str, labels: list[str], horizon: int, batch_size: int, max_steps: int,
                 seed: int = 0) -> None:
        super().__init__()
        self.store_dir, self.labels, self.horizon = store_dir, list(labels), horizon
        self.batch_size, self.max_steps, self.seed = batch_size, max_steps, seed

    def train_dataloader(self) -> DataLoader:
        trainer = self.trainer
        ds = LabelledWindowDataset(MotionStore(f"{self.store_dir}/train"), self.labels, self.horizon, self.seed)
        sampler = StepBatchSampler(self.batch_size, self.max_steps, lambda: trainer.global_step,
                                   trainer.global_rank, trainer.world_size)
        return DataLoader(ds, batch_sampler=sampler, num_workers=0)
