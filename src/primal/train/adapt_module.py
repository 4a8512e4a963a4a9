"""Lightning module for adapting a frozen base model (docs/adaptation.md#training).

:class:`AdaptModule` is :class:`~primal.train.module.MotorModule` (same losses, EMA, per-step
seeding, so resuming is exact) whose network is an adaptor over the EMA weights of a trained
base checkpoint, trained with the control of each window:
  action  y = the window's label (batch key ``label``);
  target  y = the canonical pelvis XZ of the window's last state (where the body got to, in the
          frame of its first state), in metres.
The base checkpoint is read when the module is built; on resume Lightning then restores the
adaptor's (and its EMA's) trained weights over it, so nothing is re-initialised.
Hyper-parameters: ``model`` = {base_checkpoint, method, control, num_actions, labels};
``train`` and ``body`` as for pretraining (self-seeding is off: the paper adapts on clean windows).
"""
from __future__ import annotations

import torch

from primal.models.adapt import build_adaptor
from primal.models.adapt.checkpoint import load_base
from primal.motion.layout import LAYOUT
from primal.train.module import MotorModule


def target_of_windows(x0: torch.Tensor) -> torch.Tensor:
    """Canonical windows (B, N, D) -> the last state's pelvis XZ (B, 2)."""
    return LAYOUT.get_joints(x0[:, -1])[:, 0, [0, 2]]


class AdaptModule(MotorModule):
    def __init__(self, model: dict, train: dict, body: dict) -> None:
        train = {**train, "self_seed": {**dict(train.get("self_seed", {})), "prob": 0.0}}
        super().__init__(model, train, body)
        self._y = self._labels = None  # the control of the current batch

    def build_model(self, model: dict) -> torch.nn.Module:
        base, _ = load_base(model["base_checkpoint"], ema=True)
        return build_adaptor(base, model["method"], model["control"], int(model.get("num_actions", 5)))

    def on_train_batch_start(self, batch, batch_idx) -> None:
        super().on_train_batch_start(batch, batch_idx)
        self._labels = batch.get("label")

    def losses(self, x0, betas, g, seed=None):
        control = self.hparams["model"]["control"]
        if control == "action":
            if self._labels is None:
                raise ValueError("action adaptation needs labelled windows (batch key 'label')")
            self._y = self._labels.to(x0.device)
        else:
            self._y = target_of_windows(x0)
        try:
            return super().losses(x0, betas, g, seed)
        finally:
            self._y = None

    def denoise(self, x_t, t, condition):
        return self.model(x_t, t, condition, self._y, 1.0)

    def configure_optimizers(self):
        params = [p for p in self.model.parameters() if p.requires_grad]
        return torch.optim.AdamW(params, lr=self.cfg.lr, betas=tuple(self.cfg.adam_betas),
                                 weight_decay=self.cfg.weight_decay)
