"""DVC stage `pretrain@<variant>`: train a denoiser on the prepared store (docs/diffusion.md).

Also the sweep entry point: `python pipelines/pretrain.py -m model=incontext,adaln data.horizon=8,15`.
The baselines of docs/models.md#baselines train here too (`model=dip`, `model=dart`): their windows come from the
model's `history` + `future` (conf/model/{dip,dart}.yaml), not from `data.horizon`.
"""
from __future__ import annotations

import shutil

import hydra
from omegaconf import DictConfig, OmegaConf

from common import ROOT, resume_point, save_config, tracked, training_figures, without_max_steps

import lightning as L  # noqa: E402
from lightning.pytorch.callbacks import ModelCheckpoint  # noqa: E402
from lightning.pytorch.loggers import CSVLogger, MLFlowLogger  # noqa: E402

from primal.data.dataset import window_statistics  # noqa: E402
from primal.data.store import MotionStore  # noqa: E402
from primal.io_utils import atomic_path, folder_sha256, write_json  # noqa: E402
from primal.motion.normalization import normalizer_of  # noqa: E402
from primal.report.curves import plot_loss_curve  # noqa: E402
from primal.train.data_module import WindowDataModule  # noqa: E402
from primal.models.registry import model_kind, training_module  # noqa: E402
from primal.motion.layout import FPS  # noqa: E402


def module_kwargs(cfg: DictConfig) -> dict:
    t = cfg.train
    model = OmegaConf.to_container(cfg.model, resolve=True)
    if not model_kind(model["kind"]).baseline:  # PRIMAL's horizon; a baseline's windows are history + future
        model["horizon"] = cfg.data.horizon
    # a baseline declares its own (short) diffusion chain; PRIMAL's models use the diffusion group
    model["num_timesteps"] = model.get("num_timesteps", cfg.diffusion.num_timesteps)
    train = {"lr": t.lr, "lr_schedule": t.lr_schedule, "lr_min_ratio": t.lr_min_ratio,
             "adam_betas": list(t.adam_betas), "weight_decay": t.weight_decay,
             "max_steps": t.max_steps, "ema_decay": t.ema_decay, "ema_start_frac": t.ema_start_frac,
             "shape_noise": cfg.data.shape_noise, "loss": dict(t.loss), "self_seed": dict(t.self_seed),
             "normalize": bool(t.normalize),
             "seed": cfg.seed,
             "vel_scale": FPS if cfg.data.vel_unit == "m/s" else 1.0,
             "num_timesteps": model["num_timesteps"]}
    body = {"kind": cfg.body.kind, "model_path": cfg.body.model_path, "num_betas": cfg.body.num_betas}
    return {"model": model, "train": train, "body": body}


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float:
    t = cfg.train
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    ckpt_dir, out_dir, report_dir = ROOT / t.ckpt_dir, ROOT / t.out_dir, ROOT / t.report_dir
    last = ckpt_dir / "last.ckpt"
    kwargs = module_kwargs(cfg)
    identity = {"module": without_max_steps(kwargs), "data": folder_sha256(ROOT / cfg.data.store_dir / "train")}
    resume = resume_point(ckpt_dir, t.resume, t.max_steps, identity)
    if resume is None:
        shutil.rmtree(report_dir / "log", ignore_errors=True)  # a fresh run's curve starts clean
    with tracked(cfg, f"pretrain/{t.variant}", variant=t.variant, resumed_from=resume or "") as run:
        loggers = [CSVLogger(str(report_dir / "log"), name="")]  # one version per (resumed) run
        if run.enabled:
            loggers.append(MLFlowLogger(experiment_name=cfg.experiment, tracking_uri=cfg.tracking.uri,
                                        run_id=run.run_id))
        accelerator = t.accelerator if t.accelerator != "auto" else (
            "gpu" if str(cfg.device).startswith("cuda") else "cpu")
        trainer = L.Trainer(
            max_steps=t.max_steps, accelerator=accelerator, devices=t.devices, strategy=t.strategy,
            num_nodes=t.num_nodes, precision=t.precision, gradient_clip_val=t.gradient_clip_val,
            log_every_n_steps=t.log_every_n_steps, logger=loggers, use_distributed_sampler=False,
            deterministic=True, enable_model_summary=False, default_root_dir=str(ckpt_dir),
            max_epochs=-1, callbacks=[ModelCheckpoint(dirpath=str(ckpt_dir), every_n_train_steps=t.ckpt_every,
                                                     save_last=True, save_top_k=-1, filename="{step}")])
        module = training_module(cfg.model.kind)(**kwargs)
        if resume is None and normalizer_of(module.model) is not None:  # a resumed run restores its statistics
            module.fit_normalizer(*window_statistics(MotionStore(ROOT / cfg.data.store_dir / "train"), module.window_states,
                                                     module.body, cfg.data.shape_noise, module.cfg.vel_scale,
                                                     seed=cfg.seed))
        data = WindowDataModule(str(ROOT / cfg.data.store_dir), module.loaded_states, t.batch_size,
                                t.max_steps, cfg.seed, t.num_workers)
        trainer.fit(module, datamodule=data, ckpt_path=resume)
        if trainer.global_rank != 0:
            return 0.0
        with atomic_path(out_dir) as tmp:
            tmp.mkdir()
            shutil.copy(last, tmp / "model.ckpt")
            if t.keep_steps:  # the intermediate checkpoints, for the fidelity study's training-budget rows
                (tmp / "steps").mkdir()
                for p in ckpt_dir.glob("step=*.ckpt"):
                    shutil.copy(p, tmp / "steps" / p.name)
            save_config(cfg, tmp / "config.yaml")
        metrics = training_figures(trainer, report_dir, resume is not None)
        metrics.update({"steps": trainer.global_step, "parameters": sum(p.numel() for p in module.model.parameters()),
                        "variant": t.variant, "profile": cfg.profile_name})
        write_json(report_dir / "metrics.json", metrics)
        plot_loss_curve(sorted((report_dir / "log").glob("version_*/metrics.csv")), report_dir / "loss.csv", report_dir / "loss.png",
                        title=f"{t.variant} ({cfg.profile_name} profile)")
        run.set_tags({"checkpoint": str(out_dir / "model.ckpt")})
        run.log_artifact(report_dir / "loss.png")
        run.log_artifact(ROOT / cfg.data.report_dir / "data_report.json")
        return metrics.get("loss", float("nan"))


if __name__ == "__main__":
    main()
