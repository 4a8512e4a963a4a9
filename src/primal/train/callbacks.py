"""Lightning callbacks of the training stages."""
from __future__ import annotations

from collections.abc import Callable

import lightning as L


class AtFitStart(L.Callback):
    """Calls ``action()`` once training starts, on the global rank zero only: after every rank has
    set up (the checkpoint callback included) and before the first step. It keeps no state, so
    checkpoints are the same with it as without it."""

    def __init__(self, action: Callable[[], None]) -> None:
        self.action = action

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.is_global_zero:
            self.action()
