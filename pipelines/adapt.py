"""`pipelines/adapt.py`: adapt a frozen pretrained base model to a control (docs/adaptation.md).

  python pipelines/adapt.py adapt.method=controlnet adapt.control=action
  python pipelines/adapt.py adapt.method=omnicontrolnet adapt.control=target adapt.base_variant=incontext_15f
  python pipelines/adapt.py adapt.data_root=/path/to/my_labelled_mocap      # <root>/<label>/<files>

Action control: the labelled store ``adapt.store_dir`` (prepared first, by
pipelines/prepare_actions.py, unless ``adapt.prepare_data=false`` as in the DVC stages: the
embedded SYNTHETIC clips unless ``adapt.data_root``); training draws its non-overlapping 16-frame
windows. Target control: random windows of the prepared pretraining
store. Training is Lightning with pretraining's machinery (per-step seeding, EMA, checkpoints every
``adapt.ckpt_every`` steps, exact resume from ``<ckpt_dir>/last.ckpt``, MLflow). Outputs:
``<out_dir>/adaptor.pt`` (EMA of the trainable weights + the base checkpoint's path and sha256,
primal.models.adapt.checkpoint), ``config.yaml``; ``<report_dir>/metrics.json``, loss curve.
"""
from __future__ import annotations

import shutil
import time
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from common import ROOT, resume_point, save_config, tracked, training_figures, without_max_steps

import lightning as L  # noqa: E402
import torch  # noqa: E402
from lightning.pytorch.callbacks import ModelCheckpoint  # noqa: E402
from lightning.pytorch.loggers import CSVLogger, MLFlowLogger  # noqa: E402

from prepare_actions import prepare_labelled_data  # noqa: E402
from primal.data.store import MotionStore  # noqa: E402
from primal.io_utils import atomic_path, file_sha256, folder_sha256, write_json  # noqa: E402
from primal.models.adapt import ADAPTORS  # noqa: E402
from primal.models.adapt.checkpoint import base_hyperparameters, save_adaptor  # noqa: E402
from primal.models.adapt.controls import CONTROLS  # noqa: E402
from primal.report.curves import plot_loss_curve  # noqa: E402
from primal.train.adapt_data import LabelledWindowDataModule  # noqa: E402
from primal.train.adapt_module import AdaptModule  # noqa: E402
from primal.train.data_module import WindowDataModule  # noqa: E402


def labels_of(store_dir: Path) -> list[str]:
    """The labels of a prepared labelled store: its train split's subsets, alphabetical."""
    train = store_dir / "train"
    if not train.is_dir():
        raise SystemExit(f"{store_dir}: no labelled store; run `python pipelines/prepare_actions.py` "
                         "(or adapt.prepare_data=true)")
    return sorted(set(MotionStore(train).meta["subsets"]))


def module_kwargs(cfg: DictConfig, base_hp: dict, labels: list[str]) -> dict:
    a, base_train = cfg.adapt, dict(base_hp["train"])
    model = {"base_checkpoint": str(ROOT / a.base_checkpoint), "method": a.method, "control": a.control,
             "num_actions": max(len(labels), 1), "labels": list(labels)}
    train = {**{k: base_train[k] for k in ("shape_noise", "loss", "normalize", "vel_scale", "num_timesteps")},
             "lr": a.lr, "adam_betas": list(cfg.train.adam_betas), "weight_decay": cfg.train.weight_decay,
             "max_steps": a.max_steps, "ema_decay": a.ema_decay, "ema_start_frac": a.ema_start_frac,
             "seed": cfg.seed}
    return {"model": model, "train": train, "body": dict(base_hp["body"])}


@hydra.main(config_path="../conf", config_name="adaptation", version_base="1.3")
def main(cfg: DictConfig) -> float:
    a = cfg.adapt
    if a.control not in CONTROLS:
        raise SystemExit(f"adapt.control must be one of {list(CONTROLS)}, got {a.control!r}")
    if a.method not in ADAPTORS:
        raise SystemExit(f"adapt.method must be one of {sorted(ADAPTORS)}, got {a.method!r}")
    base_ckpt = ROOT / a.base_checkpoint
    if not base_ckpt.is_file():
        raise SystemExit(f"{base_ckpt}: base checkpoint not found; train it first (dvc repro pretrain@{a.base_variant})")
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    ckpt_dir, out_dir, report_dir = ROOT / a.ckpt_dir, ROOT / a.out_dir, ROOT / a.report_dir
    base_hp = base_hyperparameters(base_ckpt)
    with tracked(cfg, f"adapt/{a.variant}", variant=a.variant) as run:
        if a.control == "action" and a.prepare_data:
            prepare_labelled_data(cfg)
        labels = labels_of(ROOT / a.store_dir) if a.control == "action" else []
        kwargs = module_kwargs(cfg, base_hp, labels)
        data_dir = ROOT / (a.store_dir if a.control == "action" else cfg.data.store_dir) / "train"
        identity = {"module": without_max_steps(kwargs), "base": file_sha256(base_ckpt), "data": folder_sha256(data_dir)}
        resume = resume_point(ckpt_dir, a.resume, a.max_steps, identity)
        run.set_tags({"resumed_from": resume or ""})
        if resume is None:
            shutil.rmtree(report_dir / "log", ignore_errors=True)
        module = AdaptModule(**kwargs)
        horizon = module.window_states
        if a.control == "action":
            data = LabelledWindowDataModule(str(ROOT / a.store_dir), labels, horizon, a.batch_size, a.max_steps,
                                            cfg.seed)
        else:
            data = WindowDataModule(str(ROOT / cfg.data.store_dir), horizon, a.batch_size, a.max_steps, cfg.seed)
        loggers = [CSVLogger(str(report_dir / "log"), name="")]
        if run.enabled:
            loggers.append(MLFlowLogger(experiment_name=cfg.experiment, tracking_uri=cfg.tracking.uri,
                                        run_id=run.run_id))
        trainer = L.Trainer(
            max_steps=a.max_steps, accelerator="gpu" if str(cfg.device).startswith("cuda") else "cpu", devices=1,
            log_every_n_steps=a.log_every_n_steps, logger=loggers, use_distributed_sampler=False,
            deterministic=True, enable_model_summary=False, default_root_dir=str(ckpt_dir), max_epochs=-1,
            callbacks=[ModelCheckpoint(dirpath=str(ckpt_dir), every_n_train_steps=a.ckpt_every, save_last=True,
                                       save_top_k=-1, filename="{step}")])
        step0 = 0 if resume is None else int(torch.load(resume, map_location="cpu", weights_only=True,
                                                        mmap=True)["global_step"])
        t0 = time.perf_counter()
        trainer.fit(module, datamodule=data, ckpt_path=resume)
        seconds = time.perf_counter() - t0
        ema = module.ema.model.state_dict()
        weights = {k: ema[k] for k in module.model.trainable_state()}
        with atomic_path(out_dir) as tmp:
            tmp.mkdir()
            save_adaptor(tmp / "adaptor.pt", module.model, base_ckpt, labels=labels,
                         config=OmegaConf.to_container(a, resolve=True), ema=True, weights=weights)
            save_config(cfg, tmp / "config.yaml")
        metrics = training_figures(trainer, report_dir, resume is not None)
        trained = trainer.global_step - step0
        if trained or "steps_per_s" not in metrics:  # else: the figures of the run that trained
            metrics.update({"steps_this_run": trained, "steps_per_s": trained / seconds if trained else 0.0,
                            "fit_seconds": seconds})
        metrics.update({"steps": trainer.global_step, "trainable_parameters": sum(v.numel() for v in weights.values()),
                        "variant": a.variant, "profile": cfg.profile_name, "labels": labels})
        write_json(report_dir / "metrics.json", metrics)
        plot_loss_curve(sorted((report_dir / "log").glob("version_*/metrics.csv")), report_dir / "loss.csv",
                        report_dir / "loss.png", title=f"adapt {a.variant} ({cfg.profile_name} profile)")
        run.set_tags({"adaptor": str(out_dir / "adaptor.pt")})
        print(f"adaptor {a.variant}: {trainer.global_step} steps ({metrics['steps_per_s']:.2f} steps/s), "
              f"wrote {out_dir / 'adaptor.pt'}")
        return metrics.get("loss", float("nan"))


if __name__ == "__main__":
    main()
