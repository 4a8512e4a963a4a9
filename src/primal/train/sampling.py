"""Deterministic, resumable sampling of training windows."""
from __future__ import annotations

from collections.abc import Callable, Iterator

from torch.utils.data import Sampler


class StepBatchSampler(Sampler[list[int]]):
    """Batch ``s`` of rank ``r`` is the index range ``[(s * W + r) * B, (s * W + r + 1) * B)``.

    Training is one long pass; iteration starts at the trainer's current global step, read when
    the loader is (re)started. With a dataset whose items depend only on their index, the batches
    after a resume are exactly those an uninterrupted run would have drawn, whatever step the
    checkpoint was written at.
    """

    def __init__(self, batch_size: int, max_steps: int, step_fn: Callable[[], int], rank: int = 0,
                 world_size: int = 1) -> None:
        self.batch_size, self.max_steps, self.step_fn = batch_size, max_steps, step_fn
        self.rank, self.world_size = rank, world_size

    def __len__(self) -> int:
        return max(self.max_steps - self.step_fn(), 0)

    def __iter__(self) -> Iterator[list[int]]:
        b = self.batch_size
        for s in range(self.step_fn(), self.max_steps):
            start = (s * self.world_size + self.rank) * b
            yield list(range(start, start + b))
