"""Lightning module for pretraining a denoiser (SPEC §4).

:class:`MotorModule` trains PRIMAL's denoisers; the baselines of SPEC §9 subclass it
(:mod:`primal.train.baseline_modules`) and override the hooks ``build_model``, ``window_states``,
``losses`` and ``make_sampler``. :func:`module_class` / :func:`load_module` pick the class from the
model ``kind``, so a checkpoint of any of them loads through one call.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import lightning as L
import torch

from primal.body.models import make_body
from primal.data.dataset import canonical_batch
from primal.diffusion.sampler import DDPMSampler
from primal.diffusion.schedule import NoiseSchedule
from primal.models.factory import DenoiserConfig, build_denoiser
from primal.train.ema import EMA
from primal.train.losses import LossWeights, diffusion_losses


@dataclass
class TrainConfig:
    """Optimisation settings (defaults = the paper's)."""

    lr: float = 1e-4
    adam_betas: tuple[float, float] = (0.9, 0.999)
    weight_decay: float = 0.01
    max_steps: int = 1_000_000
    ema_decay: float = 0.999
    ema_start_frac: float = 0.05
    shape_noise: float = 1.0
    loss: LossWeights = field(default_factory=LossWeights)
    vel_scale: float = 1.0  # 1: velocities in m/frame; 30: m/s
    num_timesteps: int = 50
    seed: int = 0


def step_seed(seed: int, step: int, rank: int = 0) -> int:
    """The RNG seed of one optimisation step: the same after a resume as in an unbroken run."""
    return (seed * 1_000_003 + step * 7_919 + rank * 104_729) % (2**63 - 1)


class MotorModule(L.LightningModule):
    """Denoiser + EMA + diffusion losses; all randomness of a step is derived from (seed, step)."""

    def __init__(self, model: dict, train: dict, body: dict) -> None:
        super().__init__()
        self.save_hyperparameters()
        loss = train.pop("loss", {}) if isinstance(train, dict) else {}
        self.cfg = TrainConfig(**{**train, "loss": LossWeights(**loss)})
        self.model = self.build_model(dict(model))
        self.ema = EMA(self.model, self.cfg.ema_decay, int(self.cfg.ema_start_frac * self.cfg.max_steps))
        self.body = make_body(**body)
        self.schedule = NoiseSchedule(self.cfg.num_timesteps)
        self._t_last = None

    # --- hooks the baselines override ----------------------------------------------------------
    def build_model(self, model: dict) -> torch.nn.Module:
        return build_denoiser(DenoiserConfig(**model))

    @property
    def window_states(self) -> int:
        """Canonical states per training window (the data module loads one frame more)."""
        return self.model.horizon

    def losses(self, x0: torch.Tensor, betas: torch.Tensor, g: torch.Generator) -> dict[str, torch.Tensor]:
        """Loss terms (``loss`` = their weighted sum) of canonical windows x0 (B, N, D), RNG ``g``."""
        b = x0.shape[0]
        t = torch.randint(0, self.cfg.num_timesteps, (b,), generator=g).to(self.device)
        noise = torch.randn(x0.shape, generator=g).to(x0)
        x_t = self.schedule.add_noise(x0, noise, t)
        x0_hat = self.model(x_t, t, x0[:, 0])
        return diffusion_losses(x0_hat, x0, betas, self.body, self.cfg.loss, vel_scale=self.cfg.vel_scale)

    def make_sampler(self, spacing: str = "trailing"):
        """The sampler of this model's rollouts (DDPM over the training schedule)."""
        return DDPMSampler(NoiseSchedule(self.cfg.num_timesteps), spacing=spacing)

    # --- training ----------------------------------------------------------------------------------
    def on_train_batch_start(self, batch, batch_idx) -> None:
        torch.manual_seed(step_seed(self.cfg.seed, self.global_step, self.global_rank))  # dropout
        self._t_last = time.perf_counter()

    def training_step(self, batch, batch_idx):
        g = torch.Generator().manual_seed(step_seed(self.cfg.seed, self.global_step, self.global_rank) + 1)
        x0, betas = canonical_batch(batch, self.body, self.cfg.shape_noise, g, vel_scale=self.cfg.vel_scale)
        losses = self.losses(x0, betas, g)
        self.log_dict({f"train/{k}": v for k, v in losses.items()}, prog_bar=True, batch_size=x0.shape[0])
        return losses["loss"]

    def optimizer_step(self, *args, **kwargs) -> None:
        super().optimizer_step(*args, **kwargs)
        # inside the step, so a checkpoint written at the end of this batch already holds it
        self.ema.update(self.model, self.global_step)

    def on_train_batch_end(self, outputs, batch, batch_idx) -> None:
        dt = time.perf_counter() - self._t_last
        n = batch["betas"].shape[0] * self.trainer.world_size
        self.log("train/samples_per_s", n / max(dt, 1e-9), batch_size=n)

    def configure_optimizers(self):
        return torch.optim.AdamW(self.model.parameters(), lr=self.cfg.lr, betas=tuple(self.cfg.adam_betas),
                                 weight_decay=self.cfg.weight_decay)

    def denoiser(self, ema: bool = True) -> torch.nn.Module:
        """The network used for sampling: the EMA copy by default (SPEC §4)."""
        return (self.ema.model if ema else self.model).eval()


def module_class(kind: str) -> type[MotorModule]:
    """The Lightning module that trains a model ``kind`` (PRIMAL's denoisers or a baseline)."""
    from primal.models.baselines import BASELINE_KINDS

    if kind in BASELINE_KINDS:
        from primal.train.baseline_modules import BASELINE_MODULES

        return BASELINE_MODULES[kind]
    return MotorModule


def load_module(path: str, map_location: str = "cpu") -> MotorModule:
    """A trained module of the class its checkpoint's model ``kind`` names."""
    hparams = torch.load(path, map_location="cpu", weights_only=False, mmap=True)["hyper_parameters"]
    return module_class(hparams["model"].get("kind", "incontext")).load_from_checkpoint(path, map_location=map_location)


def load_denoiser(path: str, ema: bool = True, map_location: str = "cpu") -> tuple[torch.nn.Module, dict]:
    """A trained denoiser and its hyper-parameters from a Lightning checkpoint."""
    module = load_module(path, map_location=map_location)
    return module.denoiser(ema), dict(module.hparams)


def module_config(model: DenoiserConfig, train: TrainConfig, body: dict) -> dict:
    """Keyword arguments of :class:`MotorModule` from dataclasses."""
    return {"model": asdict(model), "train": asdict(train), "body": body}
