"""Lightning module for pretraining a denoiser (docs/diffusion.md).

:class:`MotorModule` trains PRIMAL's denoisers; the baselines of docs/models.md#baselines subclass it
(:mod:`primal.train.baseline_modules`) and override the hooks ``build_model``, ``window_states``,
``losses``. The class of a model ``kind`` comes from :mod:`primal.models.registry`, so a
checkpoint of any of them loads through :func:`load_module`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import lightning as L
import torch

from primal.body.models import make_body
from primal.body.rotations import aa_to_mat
from primal.data.dataset import canonical_batch
from primal.diffusion.schedule import NoiseSchedule
from primal.diffusion.settings import SamplerSettings
from primal.models.checkpoint import read_checkpoint
from primal.models.registry import build_network, make_sampler, training_module
from primal.motion.layout import LAYOUT
from primal.motion.normalization import normalizer_of, std_floor
from primal.motion.states import make_windows, reframe_states
from primal.rollout.generator import Rollout, RolloutConfig
from primal.train.ema import EMA
from primal.train.losses import LossWeights, diffusion_losses


@dataclass
class SelfSeedConfig:
    """Exposure training (student forcing one segment deep, after A-MDM, SIGGRAPH 2024).

    For a share ``prob`` of each batch (from ``start_frac`` of the steps on), the window is the one
    that follows a real window by one segment, and its condition is not the real seed but the seed
    the model's own K-step rollout of that real window hands on (post-processing included, exactly
    as at inference): the model learns to continue the data from its own slightly-off states, which
    is what it sees after the first segment of every rollout. 0 = teacher forcing (the paper).
    """

    prob: float = 0.0
    start_frac: float = 0.2
    num_steps: int = 5


@dataclass
class TrainConfig:
    """Optimisation settings (defaults = the paper's)."""

    lr: float = 1e-4
    lr_schedule: str = "constant"  # the paper | "cosine": lr x (r + (1 - r)(1 + cos(pi s / max_steps)) / 2)
    lr_min_ratio: float = 0.0  # r: where the cosine ends
    adam_betas: tuple[float, float] = (0.9, 0.999)
    weight_decay: float = 0.01
    max_steps: int = 1_000_000
    ema_decay: float = 0.999
    ema_start_frac: float = 0.05
    shape_noise: float = 1.0
    seed_noise: float = 0.0  # std of N(0, s²) added to the seed condition while training (in z when normalising; 0: the paper)
    loss: LossWeights = field(default_factory=LossWeights)
    self_seed: SelfSeedConfig = field(default_factory=SelfSeedConfig)
    normalize: bool = False  # diffuse standardised states (primal.motion.normalization); the paper: raw
    vel_scale: float = 1.0  # 1: velocities in m/frame; 30: m/s
    num_timesteps: int = 50
    seed: int = 0


LR_SCHEDULES = ("constant", "cosine")


def step_seed(seed: int, step: int, rank: int = 0) -> int:
    """The RNG seed of one optimisation step: the same after a resume as in an unbroken run."""
    return (seed * 1_000_003 + step * 7_919 + rank * 104_729) % (2**63 - 1)


class MotorModule(L.LightningModule):
    """Denoiser + EMA + diffusion losses; all randomness of a step is derived from (seed, step)."""

    def __init__(self, model: dict, train: dict, body: dict) -> None:
        super().__init__()
        self.save_hyperparameters()
        train = dict(train)
        loss, self_seed = train.pop("loss", {}), train.pop("self_seed", {})
        self.cfg = TrainConfig(**{**train, "loss": LossWeights(**loss), "self_seed": SelfSeedConfig(**self_seed)})
        if self.cfg.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"unknown train.lr_schedule {self.cfg.lr_schedule!r}; expected one of {LR_SCHEDULES}")
        self.model = self.build_model(dict(model))
        if self.self_seeding and self.history > 1:
            raise ValueError("train.self_seed needs a model conditioned on the seed alone (model.history 1), "
                             f"got history {self.history}")
        self.ema = EMA(self.model, self.cfg.ema_decay, int(self.cfg.ema_start_frac * self.cfg.max_steps))
        self.body = make_body(**body)
        self.schedule = NoiseSchedule(self.cfg.num_timesteps)
        self._t_last = None

    # --- hooks the baselines override ----------------------------------------------------------
    def build_model(self, model: dict) -> torch.nn.Module:
        # with cfg.normalize, statistics are filled by fit_normalizer before training, then saved with the weights
        return build_network(model, normalize=self.cfg.normalize)

    def fit_normalizer(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Set the state statistics of the model and of its EMA copy (models that normalise)."""
        floor = std_floor(vel_scale=self.cfg.vel_scale) if mean.shape[0] == LAYOUT.dim else None
        for net in (self.model, self.ema.model):
            net.normalizer.fit(mean, std, floor)

    @property
    def history(self) -> int:
        """Clean states the model is conditioned on, the seed last (PRIMAL: 1, the seed alone)."""
        return int(getattr(self.model, "history", 1))

    @property
    def seed_index(self) -> int:
        """Where the seed lies in a training window: the states before it are its history."""
        return self.history - 1

    @property
    def window_states(self) -> int:
        """Canonical states per training window (the data module loads one frame more): the
        history before the seed, then the N states from the seed on."""
        return self.seed_index + self.model.horizon

    @property
    def self_seeding(self) -> bool:
        """Whether windows may be seeded by the model's own rollout (:class:`SelfSeedConfig`); the
        baselines train as published."""
        return self.cfg.self_seed.prob > 0

    @property
    def loaded_states(self) -> int:
        """States per loaded window (the data module loads one frame more): two segments sharing a
        state when self-seeding, so that the second can follow the model's own first."""
        n = self.window_states
        return 2 * n - 1 if self.self_seeding else n

    def losses(self, x0: torch.Tensor, betas: torch.Tensor, g: torch.Generator,
               seed: torch.Tensor | None = None, t: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Loss terms (``loss`` = their weighted sum) of canonical windows x0 (B, N, D), RNG ``g``;
        the condition is ``seed`` (B, D), by default the window's own first state; the noise
        levels ``t`` (B,), by default drawn uniformly from ``g``. A model with a history takes
        windows of H - 1 + N states: they are moved into the seed's frame (state H - 1), the first H
        are the condition and the N from the seed on the target."""
        if self.history > 1:
            x = reframe_states(x0, betas, self.body, self.seed_index)
            x0, seed = x[:, self.seed_index:], x[:, :self.history]
        b = x0.shape[0]
        t = torch.randint(0, self.cfg.num_timesteps, (b,), generator=g).to(self.device) if t is None else t
        noise = torch.randn(x0.shape, generator=g).to(x0)
        seed = x0[:, 0] if seed is None else seed
        norm = normalizer_of(self.model)  # with one, the chain runs on z: L_simple in z, the FK terms raw
        z0, condition = (x0, seed) if norm is None else (norm(x0), norm(seed))
        if self.training and self.cfg.seed_noise > 0:  # a seed read loosely (docs/diffusion.md#noisy-seeds)
            condition = condition + self.cfg.seed_noise * torch.randn(condition.shape, generator=g).to(condition)
        out = self.denoise(self.schedule.add_noise(z0, noise, t), t, condition)
        x0_hat = out if norm is None else norm.inverse(out)
        return diffusion_losses(x0_hat, x0, betas, self.body, self.cfg.loss, vel_scale=self.cfg.vel_scale,
                                channel_std=None if norm is None else norm.std)

    def denoise(self, x_t: torch.Tensor, t: torch.Tensor, condition: torch.Tensor) -> torch.Tensor:
        """The network call of :meth:`losses` (the adaptation module adds its control here)."""
        return self.model(x_t, t, condition)

    def make_sampler(self, settings: SamplerSettings | None = None):
        """The sampler of this model's rollouts (DDPM over the training schedule; None: the defaults)."""
        return make_sampler(self.hparams["model"].get("kind", "incontext"), self.cfg.num_timesteps, settings)

    # --- training ----------------------------------------------------------------------------------
    def on_train_batch_start(self, batch, batch_idx) -> None:
        torch.manual_seed(step_seed(self.cfg.seed, self.global_step, self.global_rank))  # dropout
        self._t_last = time.perf_counter()

    def training_step(self, batch, batch_idx):
        seed_of_step = step_seed(self.cfg.seed, self.global_step, self.global_rank)
        g = torch.Generator().manual_seed(seed_of_step + 1)
        first = {**batch, "transl": batch["transl"][:, : self.window_states + 1],
                 "pose": batch["pose"][:, : self.window_states + 1]}
        x0, betas = canonical_batch(first, self.body, self.cfg.shape_noise, g, vel_scale=self.cfg.vel_scale)
        if self.self_seeding and self.global_step >= self.cfg.self_seed.start_frac * self.cfg.max_steps:
            x0, seed, share = self.self_seeded(batch, x0, betas, g, torch.Generator().manual_seed(seed_of_step + 2))
            losses = {**self.losses(x0, betas, g, seed), "self_seeded": share}
        else:
            losses = self.losses(x0, betas, g)
        self.log_dict({f"train/{k}": v for k, v in losses.items()}, prog_bar=True, batch_size=x0.shape[0])
        return losses["loss"]

    def self_seeded(self, batch: dict, x0: torch.Tensor, betas: torch.Tensor, g: torch.Generator,
                    rollout_generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(windows, seeds, share): a random ``prob`` of the windows replaced by the one that starts
        at their last state (frames N-1 .. 2N-1 of the loaded 2N), each conditioned on the seed
        that the model's own rollout of the first segment hands on (:class:`SelfSeedConfig`)."""
        cfg, n = self.cfg.self_seed, self.window_states
        pick = (torch.rand(x0.shape[0], generator=g) < cfg.prob).nonzero().flatten().to(x0.device)
        seed = x0[:, 0].clone()
        if pick.numel() == 0:
            return x0, seed, torch.zeros(())
        transl, rot, b = batch["transl"][pick], aa_to_mat(batch["pose"][pick]), betas[pick]
        rollout = Rollout(self.model, self.make_sampler(), self.body,
                          RolloutConfig(num_steps=cfg.num_steps, initial_height=None, vel_scale=self.cfg.vel_scale))
        was_training = self.model.training
        self.model.eval()
        try:
            with torch.no_grad():
                segment = next(rollout.segments(transl[:, :2], rot[:, :2], b, rollout.frames_per_segment,
                                                generator=rollout_generator))
                own = rollout.next_seed(segment, b)
        finally:
            self.model.train(was_training)
        x0 = x0.clone()
        x0[pick] = make_windows(self.body, b, transl[:, n - 1: 2 * n], rot[:, n - 1: 2 * n],
                                vel_scale=self.cfg.vel_scale)
        seed[pick] = own
        return x0, seed, torch.tensor(pick.numel() / x0.shape[0])

    def optimizer_step(self, *args, **kwargs) -> None:
        super().optimizer_step(*args, **kwargs)
        # inside the step, so a checkpoint written at the end of this batch already holds it
        self.ema.update(self.model, self.global_step)

    def on_train_batch_end(self, outputs, batch, batch_idx) -> None:
        dt = time.perf_counter() - self._t_last
        n = batch["betas"].shape[0] * self.trainer.world_size
        self.log("train/samples_per_s", n / max(dt, 1e-9), batch_size=n)

    def configure_optimizers(self):
        opt = torch.optim.AdamW(self.model.parameters(), lr=self.cfg.lr, betas=tuple(self.cfg.adam_betas),
                                weight_decay=self.cfg.weight_decay)
        if self.cfg.lr_schedule == "constant":
            return opt
        n, r = self.cfg.max_steps, self.cfg.lr_min_ratio
        factor = lambda s: r + (1 - r) * 0.5 * (1 + math.cos(math.pi * min(s, n) / n))  # noqa: E731
        cosine = torch.optim.lr_scheduler.LambdaLR(opt, factor)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": cosine, "interval": "step"}}  # resumes with the run

    def denoiser(self, ema: bool = True) -> torch.nn.Module:
        """The network used for sampling: the EMA copy by default (docs/diffusion.md)."""
        return (self.ema.model if ema else self.model).eval()


def load_module(path: str, map_location: str = "cpu") -> MotorModule:
    """A trained Lightning module (to resume or inspect training) of the class its checkpoint's kind
    names; the checkpoint is read without unpickling first. Inference needs no Lightning module:
    :func:`primal.models.checkpoint.load_trained`."""
    hparams = read_checkpoint(path)["hyper_parameters"]
    return training_module(hparams["model"].get("kind", "incontext")).load_from_checkpoint(
        path, map_location=map_location, weights_only=True)
