"""Lightning callbacks of the training stages."""
from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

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


class FinalCheckpoint(L.Callback):
    """Saves ``step=<n>.ckpt`` and ``last.ckpt`` in ``dirpath`` when training ends on a step the periodic
    checkpoints (every ``ckpt_every`` steps) missed, so the last checkpoint is always the trained model and
    a finished run resumed again trains nothing. Keeps no state."""

    def __init__(self, dirpath: str | Path) -> None:
        self.dirpath = Path(dirpath)

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        step = trainer.global_step
        path = self.dirpath / f"step={step}.ckpt"
        if step == 0 or path.exists():
            return
        trainer.save_checkpoint(str(path))
        if trainer.is_global_zero:
            shutil.copyfile(path, self.dirpath / "last.ckpt")
