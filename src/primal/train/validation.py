"""Held-out loss during pretraining: is the denoiser learning motion or memorising its windows?

Two fixed sets of windows are scored the same way every ``every`` steps and at the end: windows of
the training split (``heldin``) and windows of whole sequences training never sees (``val``: the
store's test split). Each set is scored per noise-level bucket (fractions of the model's T, e.g.
t in [0, 10), [10, 25), [25, 50) for T = 50) with the same noise draws every time, on the model
being trained, in eval mode (no dropout). A val loss that rises while the held-in loss falls is
memorisation. The training step's own randomness is untouched: every draw here comes from
generators of this module, so a run trains the same weights with or without it.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import lightning as L
import torch
from torch.utils.data import default_collate

from primal.data.dataset import WindowDataset, canonical_batch
from primal.data.store import MotionStore

SETS = ("heldin", "val")


@dataclass(frozen=True)
class ValidationSettings:
    """``train.validation``: how often, on how many windows, over which noise-level buckets."""

    every: int                 # steps between evaluations (and one at the end); 0: off
    windows: int               # windows per set
    buckets: list[float]       # bucket edges as fractions of the model's T, from 0 to 1
    batch_size: int            # windows per forward pass
    split: str = "test"        # the store split of the held-out set (whole sequences)

    def __post_init__(self) -> None:
        b = list(self.buckets)
        if len(b) < 2 or b[0] != 0 or b[-1] != 1 or any(x >= y for x, y in zip(b, b[1:])):
            raise ValueError(f"train.validation.buckets must rise from 0 to 1, got {b}")
        if self.every < 0 or self.windows < 1 or self.batch_size < 1:
            raise ValueError(f"train.validation: every >= 0, windows >= 1 and batch_size >= 1 "
                             f"(got {self.every}, {self.windows}, {self.batch_size})")


def bucket_edges(fractions: list[float], num_timesteps: int) -> list[tuple[int, int]]:
    """Integer timestep ranges [lo, hi) of the buckets (each at least one step wide)."""
    edges = [round(f * num_timesteps) for f in fractions]
    return [(lo, max(hi, lo + 1)) for lo, hi in zip(edges, edges[1:])]


def bucket_name(lo: int, hi: int) -> str:
    return f"t{lo}-{hi}"


class HeldOutLoss(L.Callback):
    """Logs ``<set>/loss`` and ``<set>/loss_t<lo>-<hi>`` for both sets to every logger of the trainer
    (the CSV log, MLflow); ``history`` keeps this process's evaluations."""

    def __init__(self, store_dir: str, settings: ValidationSettings, seed: int) -> None:
        self.store_dir, self.settings, self.seed = store_dir, settings, seed
        self.history: list[dict] = []
        self._sets: dict | None = None

    # --- the fixed sets --------------------------------------------------------------------------
    def _windows(self, module, split: str, salt: int):
        s = self.settings
        ds = WindowDataset(MotionStore(f"{self.store_dir}/{split}"), module.loaded_states, self.seed + salt)
        batch = default_collate([ds[i] for i in range(s.windows)])
        n = module.window_states + 1
        batch = {**batch, "transl": batch["transl"][:, :n], "pose": batch["pose"][:, :n]}
        x0, betas = canonical_batch(batch, module.body, 0.0, vel_scale=module.cfg.vel_scale)
        g = torch.Generator().manual_seed(self.seed + salt)
        draws = []  # per bucket: its range, its noise levels, the seed of its noise (drawn anew each time)
        for lo, hi in bucket_edges(s.buckets, module.cfg.num_timesteps):
            draws.append(((lo, hi), torch.randint(lo, hi, (s.windows,), generator=g), self.seed + salt * 1000 + hi))
        return x0, betas, draws

    def setup(self, trainer, pl_module, stage: str) -> None:
        held_out = Path(self.store_dir) / self.settings.split
        if self.settings.every and not (held_out / "meta.json").is_file():
            raise FileNotFoundError(f"{held_out}: no held-out split for train.validation "
                                    f"(set train.validation.every=0 to train without a validation curve)")
        if self.settings.every and self._sets is None:
            self._sets = {"heldin": self._windows(pl_module, "train", 1),
                          "val": self._windows(pl_module, self.settings.split, 2)}

    # --- scoring ---------------------------------------------------------------------------------
    @torch.no_grad()
    def evaluate(self, module) -> dict[str, float]:
        """Mean loss of each set, per bucket and over all buckets (the buckets weigh the same)."""
        was_training = module.training
        module.eval()
        out = {}
        try:
            for name, (x0, betas, draws) in self._sets.items():
                per_bucket = []
                for (lo, hi), t, noise_seed in draws:
                    g, total = torch.Generator().manual_seed(noise_seed), 0.0
                    for i in range(0, x0.shape[0], self.settings.batch_size):
                        sl = slice(i, i + self.settings.batch_size)
                        loss = module.losses(x0[sl].to(module.device), betas[sl].to(module.device), g,
                                             t=t[sl].to(module.device))["loss"]
                        total += float(loss) * len(t[sl])
                    out[f"{name}/loss_{bucket_name(lo, hi)}"] = total / len(t)
                    per_bucket.append(total / len(t))
                out[f"{name}/loss"] = sum(per_bucket) / len(per_bucket)
        finally:
            module.train(was_training)
        out["val/gap"] = out["val/loss"] / out["heldin/loss"] - 1.0
        return out

    def _log(self, trainer, module) -> None:
        step = trainer.global_step
        if not trainer.is_global_zero or (self.history and self.history[-1]["step"] == step):
            return
        metrics = self.evaluate(module)
        self.history.append({"step": step, **metrics})
        for logger in trainer.loggers:
            logger.log_metrics(metrics, step=step)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        if self.settings.every and trainer.global_step % self.settings.every == 0:
            self._log(trainer, pl_module)

    def on_train_end(self, trainer, pl_module) -> None:
        if self.settings.every:
            self._log(trainer, pl_module)
