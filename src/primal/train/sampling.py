"""Deterministic, resumable sampling of training windows."""
from __future__ import annotations

from torch.utils.data import Sampler


class EpochSampler(Sampler[int]):
    """Indices ``epoch * length + i`` for this rank's share of an epoch.

    Lightning calls ``set_epoch`` at each epoch start, so together with a dataset whose items
    depend only on their index, an epoch's batches are the same whether training ran through or
    resumed from the checkpoint written at the end of the previous epoch.
    """

    def __init__(self, length: int, rank: int = 0, world_size: int = 1) -> None:
        self.length, self.rank, self.world_size, self.epoch = length, rank, world_size, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(range(self.rank, self.length, self.world_size))

    def __iter__(self):
        base = self.epoch * self.length
        return iter(base + i for i in range(self.rank, self.length, self.world_size))
