"""Training stages' bookkeeping: typed settings from a config group, which checkpoint a run
resumes, the Lightning trainer they share, and the figures a run reports.

Lightning is imported inside the functions that need it: entry points that only import this
module's bookkeeping stay fast.
"""
from __future__ import annotations

import dataclasses
import json
import shutil
import warnings
from pathlib import Path
from typing import TypeVar

from omegaconf import DictConfig, OmegaConf

RUN_IDENTITY = "run.json"  # in a checkpoint folder: what its checkpoints were trained as (resume_point)

S = TypeVar("S")


def settings_of(cls: type[S], node: DictConfig) -> S:
    """A config group as its settings dataclass ``cls``, built once: every key of the group is a
    field (no defaults in ``cls``: the group's YAML holds each default); values are the config's
    resolved values as they are (no type coercion, so what they feed stays exactly what it was)."""
    values = OmegaConf.to_container(node, resolve=True)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown, missing = [k for k in values if k not in names], [k for k in names if k not in values]
    problems = [f"unknown keys {unknown}"] * bool(unknown) + [f"no value for {missing}"] * bool(missing)
    if problems:
        raise ValueError(f"{cls.__name__}: the config group has {'; '.join(problems)}")
    return cls(**values)


def _identity_json(identity: dict) -> dict:
    return json.loads(json.dumps(identity, sort_keys=True, default=str))


def resume_point(ckpt_dir: Path, resume: bool, max_steps: int, identity: dict) -> str | None:
    """The checkpoint a training run resumes from: ``<ckpt_dir>/last.ckpt`` when resuming is on, it
    has not gone past ``max_steps`` and it was trained as this run (``identity``: its settings
    without ``max_steps``, and whatever else makes its result, e.g. the base weights' hash; kept in
    ``<ckpt_dir>/run.json`` by :func:`write_identity`). Otherwise the folder is removed and training
    starts afresh: a longer run's or a differently configured run's weights are not this run's
    result. The identity of a fresh run is written when training starts (:func:`make_trainer`), so
    Lightning finds no folder, not one holding a stale run's files; and no rank of a distributed
    run writes anything before every rank has passed here."""
    import torch

    ckpt_dir = Path(ckpt_dir)
    last, marker = ckpt_dir / "last.ckpt", ckpt_dir / RUN_IDENTITY
    if resume and last.exists():
        step = int(torch.load(last, map_location="cpu", weights_only=True, mmap=True)["global_step"])
        same = marker.is_file() and json.loads(marker.read_text()) == _identity_json(identity)
        if step <= int(max_steps) and same:
            return str(last)
        why = (f"{step} steps trained, more than max_steps={max_steps}" if step > int(max_steps) else
               f"trained with other settings than this run's ({marker.name} {'differs' if marker.is_file() else 'missing'})")
        print(f"{last}: {why}: not resumed, training afresh")
    shutil.rmtree(ckpt_dir, ignore_errors=True)
    return None


FIGURES = "figures.json"  # a run's training figures, beside its checkpoints (:func:`training_figures`)


def write_identity(ckpt_dir: Path, identity: dict) -> None:
    """``<ckpt_dir>/run.json``: what the checkpoints in ``ckpt_dir`` are trained as (:func:`resume_point`)."""
    ckpt_dir = Path(ckpt_dir)
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    (ckpt_dir / RUN_IDENTITY).write_text(json.dumps(_identity_json(identity), indent=1, sort_keys=True) + "\n")


def without_max_steps(kwargs: dict) -> dict:
    """Module kwargs as a run's identity (:func:`resume_point`): a resumed run may train longer."""
    return {**kwargs, "train": {k: v for k, v in kwargs["train"].items() if k != "max_steps"}}


def make_trainer(cfg: DictConfig, run, ckpt_dir: Path, report_dir: Path, identity: dict, *, max_steps: int,
                 ckpt_every: int, log_every_n_steps: int, callbacks: list | None = None, **hardware):
    """The Lightning trainer of a training stage: a checkpoint every ``ckpt_every`` steps and at the last
    (each an exact resume point) and ``last.ckpt`` in ``ckpt_dir``, with the run's ``identity`` next to
    them; the loss curve's CSV log under ``<report_dir>/log`` (one version per (resumed) run) and
    the stage's MLflow run when tracking is on; ``callbacks``: the stage's own. ``hardware``: more of the Trainer's arguments
    (accelerator, devices, strategy, precision, ...), as the stage's settings give them."""
    import lightning as L
    from lightning.pytorch.callbacks import ModelCheckpoint
    from lightning.pytorch.loggers import CSVLogger, MLFlowLogger

    from primal.train.callbacks import AtFitStart, FinalCheckpoint
    from primal.train.quiet import quiet_lightning

    quiet_lightning()
    loggers = [CSVLogger(str(report_dir / "log"), name="")]
    if run.enabled:
        loggers.append(MLFlowLogger(experiment_name=cfg.experiment, tracking_uri=cfg.tracking.uri,
                                    run_id=run.run_id))
    checkpoints = ModelCheckpoint(dirpath=str(ckpt_dir), every_n_train_steps=ckpt_every, save_last=True,
                                  save_top_k=-1, filename="{step}")
    return L.Trainer(max_steps=max_steps, **hardware, log_every_n_steps=log_every_n_steps, logger=loggers,
                     use_distributed_sampler=False, deterministic=True, enable_model_summary=False,
                     default_root_dir=str(ckpt_dir), max_epochs=-1,
                     callbacks=[checkpoints, FinalCheckpoint(ckpt_dir), AtFitStart(lambda: write_identity(ckpt_dir, identity)),
                                *(callbacks or [])])


def fit(trainer, module, data, resume: str | None, frozen_modules: bool = False) -> None:
    """``trainer.fit`` from ``resume`` (None: afresh), without the warnings that are this design's
    intent: a resumed run's checkpoint folder holds its own checkpoints, and a finished run
    resumed again (``dvc repro`` after a code change) has no batch left to train; an adaptor's
    frozen base model stays in eval mode (``frozen_modules``)."""
    with warnings.catch_warnings():
        if resume is not None:
            warnings.filterwarnings("ignore", message=r"Checkpoint directory .* exists and is not empty")
            warnings.filterwarnings("ignore", message=r"Total length of `\w+` across ranks is zero")
        if frozen_modules:
            warnings.filterwarnings("ignore", message=r"Found \d+ module\(s\) in eval mode at the start of training")
        trainer.fit(module, datamodule=data, ckpt_path=resume)


def training_figures(trainer, ckpt_dir: Path, **stage_figures) -> dict:
    """The run's ``train/`` figures and the stage's own (``stage_figures``), also kept beside its
    checkpoints (``<ckpt_dir>/figures.json``): a run that trained no step (resumed at its end) returns
    those of the run that trained instead (``dvc repro`` removes a stage's outputs, its metrics file
    included, before it runs it)."""
    figures = {k.split("/", 1)[1]: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("train/")}
    kept = Path(ckpt_dir) / FIGURES
    if figures:
        figures.update(stage_figures)
        kept.write_text(json.dumps(figures, indent=1, sort_keys=True) + "\n")
        return figures
    return json.loads(kept.read_text()) if kept.is_file() else stage_figures
