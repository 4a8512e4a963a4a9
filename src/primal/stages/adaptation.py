"""Stage ``adapt@<method>_<control>``: adapt a frozen pretrained base model to a control
(docs/adaptation.md).

Action control: the labelled store ``adapt.store_dir`` (prepared first, by
:func:`primal.stages.data.prepare_labelled_data`, unless ``adapt.prepare_data=false`` as in the DVC
stages: the embedded SYNTHETIC clips unless ``adapt.data_root``); training draws its
non-overlapping 16-frame windows. Target control: random windows of the prepared pretraining
store. Training is Lightning with pretraining's machinery (per-step seeding, EMA, checkpoints every
``adapt.ckpt_every`` steps, exact resume from ``<ckpt_dir>/last.ckpt``, MLflow). Outputs:
``<out_dir>/adaptor.pt`` (EMA of the trainable weights + the base checkpoint's path and sha256,
primal.models.adapt.checkpoint), ``config.yaml``; ``<report_dir>/metrics.json``, loss curve.
"""
from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import lightning as L  # before Hydra sets up logging: Lightning keeps its own console handler
from omegaconf import DictConfig, OmegaConf

from primal.io_utils import atomic_path, file_sha256, folder_sha256, write_json
from primal.stages.common import beside_pipeline, save_config, tracked
from primal.stages.data import LABELLED_SETTINGS, prepare_labelled_data
from primal.stages.training import (fit, make_trainer, resume_point, settings_of, training_figures,
                                    without_max_steps)


@dataclass(frozen=True)
class AdaptSettings:
    """``conf/adapt``, one field per key (the defaults are the YAML's; profiles shrink the sizes)."""

    method: str                 # controlnet | omnicontrolnet | finetune
    control: str                # action | target
    base_variant: str
    base_checkpoint: str        # the pretrained base: models/<base_variant>/model.ckpt
    data_root: str              # labelled mocap <data_root>/<label>/<files>; empty: the embedded synthetic clips
    synthetic_dir: str
    synthetic_sizes: str
    store_dir: str              # the labelled store (train/, test/)
    data_report_dir: str
    prepare_data: bool          # (re)prepare the labelled store first
    test_fraction: float
    on_error: str               # skip | raise
    gamma: float                # CFG scale at inference, stored with the adaptor's config
    lr: float
    batch: dict                 # per control
    steps: dict                 # per control
    batch_size: int             # batch[control]
    max_steps: int              # steps[control]
    ema_decay: float
    ema_start_frac: float
    ckpt_every: int
    log_every_n_steps: int
    resume: bool
    variant: str
    ckpt_dir: str
    out_dir: str
    report_dir: str

    @classmethod
    def from_cfg(cls, cfg: DictConfig) -> AdaptSettings:
        return settings_of(cls, cfg.adapt)

    def check(self, root: Path) -> None:
        """A clear error for an unknown method or control, or a missing base checkpoint."""
        from primal.models.adapt import ADAPTORS
        from primal.models.adapt.controls import CONTROLS

        if self.control not in CONTROLS:
            raise SystemExit(f"adapt.control must be one of {list(CONTROLS)}, got {self.control!r}")
        if self.method not in ADAPTORS:
            raise SystemExit(f"adapt.method must be one of {sorted(ADAPTORS)}, got {self.method!r}")
        if not (root / self.base_checkpoint).is_file():
            raise SystemExit(f"{root / self.base_checkpoint}: base checkpoint not found; train it first "
                             f"(dvc repro pretrain@{self.base_variant})")


def labels_of(store_dir: Path) -> list[str]:
    """The labels of a prepared labelled store: its train split's subsets, alphabetical."""
    from primal.data.store import MotionStore

    train = store_dir / "train"
    if not train.is_dir():
        raise SystemExit(f"{store_dir}: no labelled store; run `python pipelines/prepare_actions.py` "
                         "(or adapt.prepare_data=true)")
    return sorted(set(MotionStore(train).meta["subsets"]))


def module_kwargs(cfg: DictConfig, base_hp: dict, labels: list[str], root: Path,
                  settings: AdaptSettings | None = None) -> dict:
    """The adaptation module's kwargs: the adaptor's ``model``; the base's data settings and this
    run's optimisation as ``train``; the base's ``body``. Saved in every checkpoint and in the run's
    identity: keys, their order and the values' types are part of a run's result."""
    a, base_train = settings or AdaptSettings.from_cfg(cfg), dict(base_hp["train"])
    model = {"base_checkpoint": str(root / a.base_checkpoint), "method": a.method, "control": a.control,
             "num_actions": max(len(labels), 1), "labels": list(labels)}
    train = {**{k: base_train[k] for k in ("shape_noise", "loss", "normalize", "vel_scale", "num_timesteps")},
             "lr": a.lr, "adam_betas": list(cfg.train.adam_betas), "weight_decay": cfg.train.weight_decay,
             "max_steps": a.max_steps, "ema_decay": a.ema_decay, "ema_start_frac": a.ema_start_frac,
             "seed": cfg.seed}
    return {"model": model, "train": train, "body": dict(base_hp["body"])}


def run(cfg: DictConfig, root: Path) -> float:
    """Train (or resume) the adaptor ``adapt.variant``; write its outputs; return the final loss."""
    import torch

    from primal.models.adapt.checkpoint import base_hyperparameters, save_adaptor
    from primal.report.curves import plot_loss_curve
    from primal.train.adapt_data import LabelledWindowDataModule
    from primal.train.adapt_module import AdaptModule
    from primal.train.data_module import WindowDataModule

    inputs, labelled = LABELLED_SETTINGS  # the labelled store's settings first: it may be prepared here
    beside_pipeline(cfg, (*inputs, "adapt.base_checkpoint"), (*labelled, "adapt.ckpt_dir", "adapt.out_dir", "adapt.report_dir"))
    a = AdaptSettings.from_cfg(cfg)
    a.check(root)
    base_ckpt = root / a.base_checkpoint
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    ckpt_dir, out_dir, report_dir = root / a.ckpt_dir, root / a.out_dir, root / a.report_dir
    base_hp = base_hyperparameters(base_ckpt)
    with tracked(cfg, f"adapt/{a.variant}", variant=a.variant) as run:
        if a.control == "action" and a.prepare_data:
            prepare_labelled_data(cfg, root)
        labels = labels_of(root / a.store_dir) if a.control == "action" else []
        kwargs = module_kwargs(cfg, base_hp, labels, root, a)
        store_dir = root / (a.store_dir if a.control == "action" else cfg.data.store_dir)
        identity = {"module": without_max_steps(kwargs), "base": file_sha256(base_ckpt),
                    "data": folder_sha256(store_dir / "train")}
        resume = resume_point(ckpt_dir, a.resume, a.max_steps, identity)
        run.set_tags({"resumed_from": resume or ""})
        if resume is None:
            shutil.rmtree(report_dir / "log", ignore_errors=True)
        module = AdaptModule(**kwargs)
        horizon = module.window_states
        if a.control == "action":
            data = LabelledWindowDataModule(str(store_dir), labels, horizon, a.batch_size, a.max_steps, cfg.seed)
        else:
            data = WindowDataModule(str(store_dir), horizon, a.batch_size, a.max_steps, cfg.seed)
        trainer = make_trainer(cfg, run, ckpt_dir, report_dir, identity, max_steps=a.max_steps,
                               ckpt_every=a.ckpt_every, log_every_n_steps=a.log_every_n_steps,
                               accelerator="gpu" if str(cfg.device).startswith("cuda") else "cpu", devices=1)
        step0 = 0 if resume is None else int(torch.load(resume, map_location="cpu", weights_only=True,
                                                        mmap=True)["global_step"])
        t0 = time.perf_counter()
        fit(trainer, module, data, resume, frozen_modules=True)  # the base stays frozen, in eval mode
        seconds = time.perf_counter() - t0
        ema = module.ema.model.state_dict()
        weights = {k: ema[k] for k in module.model.trainable_state()}
        with atomic_path(out_dir) as tmp:
            tmp.mkdir()
            save_adaptor(tmp / "adaptor.pt", module.model, base_ckpt, labels=labels,
                         config=OmegaConf.to_container(cfg.adapt, resolve=True), ema=True, weights=weights)
            save_config(cfg, tmp / "config.yaml")
        trained = trainer.global_step - step0
        metrics = training_figures(trainer, ckpt_dir, steps_this_run=trained, fit_seconds=seconds,
                                   steps_per_s=trained / seconds if trained else 0.0)
        metrics.update({"steps": trainer.global_step, "trainable_parameters": sum(v.numel() for v in weights.values()),
                        "variant": a.variant, "profile": cfg.profile_name, "labels": labels})
        write_json(report_dir / "metrics.json", metrics)
        plot_loss_curve(sorted((report_dir / "log").glob("version_*/metrics.csv")), report_dir / "loss.csv",
                        report_dir / "loss.png", title=f"adapt {a.variant} ({cfg.profile_name} profile)")
        run.set_tags({"adaptor": str(out_dir / "adaptor.pt")})
        print(f"adaptor {a.variant}: {trainer.global_step} steps ({metrics['steps_per_s']:.2f} steps/s), "
              f"wrote {out_dir / 'adaptor.pt'}")
        return metrics.get("loss", float("nan"))
