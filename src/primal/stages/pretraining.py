"""Stage ``pretrain@<variant>``: train a denoiser on the prepared store (docs/diffusion.md).

Also the sweep objective (``python pipelines/pretrain.py -m ...``): :func:`run` returns the final
training loss. The baselines of docs/models.md#baselines train here too (``model=dip``,
``model=dart``): their windows come from the model's ``history`` + ``future``
(conf/model/{dip,dart}.yaml), not from ``data.horizon``.

Outputs: ``<train.out_dir>/model.ckpt`` (the last checkpoint; with ``train.keep_steps`` also
``steps/``), ``config.yaml``; ``<train.report_dir>/metrics.json``, ``loss.csv``, ``loss.png``.
"""
from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import lightning as L  # before Hydra sets up logging: Lightning keeps its own console handler
from omegaconf import DictConfig, OmegaConf

from primal.io_utils import atomic_path, folder_sha256, write_json
from primal.models.registry import model_kind, training_module
from primal.motion.layout import FPS
from primal.stages.common import beside_pipeline, save_config, tracked
from primal.stages.training import (fit, make_trainer, resume_point, settings_of, training_figures,
                                    without_max_steps)


@dataclass(frozen=True)
class TrainSettings:
    """``conf/train``, one field per key (the defaults are the YAML's; profiles set the sizes)."""

    lr: float
    lr_schedule: str            # constant | cosine
    lr_min_ratio: float
    adam_betas: list[float]
    weight_decay: float
    batch_size: int
    max_steps: int
    ckpt_every: int             # steps between checkpoints (each an exact resume point)
    ema_decay: float
    ema_start_frac: float
    loss: dict                  # primal.train.losses.LossWeights
    normalize: bool
    start_windows: float        # windows that start moving drawn this many times as often (1: uniform)
    slow_walk_windows: float    # windows of a steady slow walk drawn this many times as often (1: uniform)
    speed_up_windows: float     # windows that speed up from a slow walk drawn this many times as often (1: uniform)
    seed_noise: float           # std of the noise on the seed condition while training (0: the paper)
    self_seed: dict             # primal.train.module.SelfSeedConfig
    gradient_clip_val: float | None
    num_workers: int
    accelerator: str            # cpu | gpu | auto (gpu when ``device`` is cuda)
    devices: int | str
    strategy: str
    num_nodes: int
    precision: str | int
    log_every_n_steps: int
    keep_steps: bool            # also copy the intermediate checkpoints into <out_dir>/steps/
    validation: dict            # primal.train.validation.ValidationSettings: the held-out loss curve
    resume: bool
    variant: str
    ckpt_dir: str
    out_dir: str
    report_dir: str

    @classmethod
    def from_cfg(cls, cfg: DictConfig) -> TrainSettings:
        return settings_of(cls, cfg.train)

    def module_train(self, *, shape_noise: float, seed: int, vel_scale: float, num_timesteps: int) -> dict:
        """The module's ``train`` hyper-parameters (primal.train.module.TrainConfig). Saved in every
        checkpoint and in the run's identity: keys, their order and the values' types are part of
        a run's result."""
        return {"lr": self.lr, "lr_schedule": self.lr_schedule, "lr_min_ratio": self.lr_min_ratio,
                "adam_betas": list(self.adam_betas), "weight_decay": self.weight_decay,
                "max_steps": self.max_steps, "ema_decay": self.ema_decay, "ema_start_frac": self.ema_start_frac,
                "shape_noise": shape_noise, "seed_noise": self.seed_noise, "loss": dict(self.loss), "self_seed": dict(self.self_seed),
                "normalize": bool(self.normalize), "seed": seed, "vel_scale": vel_scale,
                "num_timesteps": num_timesteps}

    def window_factors(self) -> dict[str, float]:
        """:func:`~primal.data.dataset.window_weights`'s factors, by its argument names."""
        return {"start": self.start_windows, "slow_walk": self.slow_walk_windows, "speed_up": self.speed_up_windows}

    def hardware(self, device: str) -> dict:
        """The Trainer's hardware arguments."""
        accelerator = self.accelerator if self.accelerator != "auto" else (
            "gpu" if str(device).startswith("cuda") else "cpu")
        return {"accelerator": accelerator, "devices": self.devices, "strategy": self.strategy,
                "num_nodes": self.num_nodes, "precision": self.precision,
                "gradient_clip_val": self.gradient_clip_val}


def module_kwargs(cfg: DictConfig, settings: TrainSettings | None = None) -> dict:
    """The training module's kwargs (``model``, ``train``, ``body``): its checkpoints' hyper-parameters."""
    t = settings or TrainSettings.from_cfg(cfg)
    model = OmegaConf.to_container(cfg.model, resolve=True)
    if not model_kind(model["kind"]).baseline:  # PRIMAL's horizon; a baseline's windows are history + future
        model["horizon"] = cfg.data.horizon
        for key in ("history", "history_stride"):  # the seed alone (the paper) leaves a run as before the keys
            if model.get(key) == 1:
                del model[key]
    # a baseline declares its own (short) diffusion chain; PRIMAL's models use the diffusion group
    model["num_timesteps"] = model.get("num_timesteps", cfg.diffusion.num_timesteps)
    train = t.module_train(shape_noise=cfg.data.shape_noise, seed=cfg.seed,
                           vel_scale=FPS if cfg.data.vel_unit == "m/s" else 1.0,
                           num_timesteps=model["num_timesteps"])
    body = {"kind": cfg.body.kind, "model_path": cfg.body.model_path, "num_betas": cfg.body.num_betas}
    return {"model": model, "train": train, "body": body}


def run(cfg: DictConfig, root: Path) -> float:
    """Train (or resume) ``train.variant``; write its outputs; return the final training loss."""
    from primal.data.dataset import window_statistics
    from primal.data.store import MotionStore
    from primal.motion.normalization import normalizer_of
    from primal.report.curves import plot_loss_curve, validation_curve
    from primal.train.data_module import WindowDataModule
    from primal.train.validation import HeldOutLoss, ValidationSettings

    beside_pipeline(cfg, ("data.store_dir", "data.report_dir", "data.amass_root"),
                    ("train.ckpt_dir", "train.out_dir", "train.report_dir"))
    t = TrainSettings.from_cfg(cfg)
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    ckpt_dir, out_dir, report_dir = root / t.ckpt_dir, root / t.out_dir, root / t.report_dir
    store_dir = root / cfg.data.store_dir
    kwargs = module_kwargs(cfg, t)
    identity = {"module": without_max_steps(kwargs), "data": folder_sha256(store_dir / "train")}
    for key, factor in t.window_factors().items():  # how the windows are drawn is part of a run (uniform: as
        if factor != 1:                               # before the keys)
            identity[f"{key}_windows"] = factor
    resume = resume_point(ckpt_dir, t.resume, t.max_steps, identity)
    if resume is None:
        shutil.rmtree(report_dir / "log", ignore_errors=True)  # a fresh run's curve starts clean
    held_out = HeldOutLoss(str(store_dir), ValidationSettings(**t.validation), cfg.seed)
    with tracked(cfg, f"pretrain/{t.variant}", variant=t.variant, resumed_from=resume or "") as run:
        trainer = make_trainer(cfg, run, ckpt_dir, report_dir, identity, max_steps=t.max_steps,
                               ckpt_every=t.ckpt_every, log_every_n_steps=t.log_every_n_steps,
                               callbacks=[held_out], **t.hardware(cfg.device))
        module = training_module(cfg.model.kind)(**kwargs)
        if resume is None and normalizer_of(module.model) is not None:  # a resumed run restores its statistics
            module.fit_normalizer(*window_statistics(MotionStore(store_dir / "train"), module.window_states,
                                                     module.body, cfg.data.shape_noise, module.cfg.vel_scale,
                                                     seed=cfg.seed))
        data = WindowDataModule(str(store_dir), module.loaded_states, t.batch_size, t.max_steps, cfg.seed,
                                t.num_workers, t.window_factors(), module.seed_index)
        fit(trainer, module, data, resume)
        if trainer.global_rank != 0:
            return 0.0
        with atomic_path(out_dir) as tmp:
            tmp.mkdir()
            shutil.copy(ckpt_dir / "last.ckpt", tmp / "model.ckpt")
            if t.keep_steps:  # the intermediate checkpoints, for the fidelity study's training-budget rows
                (tmp / "steps").mkdir()
                for p in ckpt_dir.glob("step=*.ckpt"):
                    shutil.copy(p, tmp / "steps" / p.name)
            save_config(cfg, tmp / "config.yaml")
        metrics = training_figures(trainer, ckpt_dir)
        metrics.update({"steps": trainer.global_step, "parameters": sum(p.numel() for p in module.model.parameters()),
                        "variant": t.variant, "profile": cfg.profile_name})
        logs = sorted((report_dir / "log").glob("version_*/metrics.csv"))
        curve = validation_curve(logs)  # every evaluation, a resumed run's earlier ones included
        if len(curve):
            metrics["validation"] = validation_summary(curve, t.validation)
            print(validation_line(t.variant, metrics["validation"]))
        write_json(report_dir / "metrics.json", metrics)
        plot_loss_curve(logs, report_dir / "loss.csv", report_dir / "loss.png",
                        title=f"{t.variant} ({cfg.profile_name} profile)", validation_csv=report_dir / "validation.csv")
        run.set_tags({"checkpoint": str(out_dir / "model.ckpt")})
        run.log_artifact(report_dir / "loss.png")
        run.log_artifact(root / cfg.data.report_dir / "data_report.json")
        return metrics.get("loss", float("nan"))


def validation_summary(curve, settings: dict) -> dict:
    """The metrics file's ``validation`` block from the held-out curve (primal.report.curves.
    validation_curve): the last held-in / held-out losses, their gap, the lowest held-out loss and
    its step, and what was held out."""
    rows = curve.to_dict("records")
    last, best = rows[-1], min(rows, key=lambda r: r["val/loss"])
    return {"step": int(last["step"]), **{k: float(v) for k, v in last.items() if k != "step"},
            "best_val_loss": float(best["val/loss"]), "best_val_step": int(best["step"]),
            "held_out": f"{settings['windows']} windows of the store's {settings['split']} split (whole sequences "
                        f"never trained on); held-in: as many training windows; eval mode, fixed noise"}


def validation_line(variant: str, v: dict) -> str:
    return (f"{variant}: held-out loss {v['val/loss']:.4f} vs held-in {v['heldin/loss']:.4f} at step {v['step']} "
            f"(gap {100 * v['val/gap']:+.1f} %; lowest held-out {v['best_val_loss']:.4f} at step {v['best_val_step']})")
