"""DVC stages `evaluate_adapt@action` (Tab. 3) and `evaluate_adapt@target`: the adapted models
(docs/adaptation.md#evaluation), every method's adaptor and the unadapted base as rows.

    python pipelines/evaluate_adapt.py eval.protocol=action        # -> reports/eval/action/
    python pipelines/evaluate_adapt.py eval.protocol=target        # -> reports/eval/target/
    python pipelines/evaluate_adapt.py eval.protocol=action eval.action.gamma=2 eval.sweep_out=DIR  # one sweep part

Action: initial states are chunks of the labelled test clips (``eval.action.per_label`` per
label); each adaptor is asked for every action from every state; R-precision from the classifier
(stage classifier). Target: the pretraining test split's states, targets at ``distances`` along
``directions_deg`` (relative to the initial facing). The report has the files of
stage evaluate's (metrics.json, per_sequence.csv, traces.csv, figures, config.yaml).
With ``eval.sweep_out`` only ``eval.action.sweep_methods`` run, without the base row, and the
metrics go to ``<sweep_out>/gamma_<gamma>/metrics.json`` (stage gamma_sweep gathers them).
"""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import torch
from omegaconf import DictConfig, OmegaConf

from primal.data.store import MotionStore
from primal.eval.action_classifier import load_classifier
from primal.eval.metrics import MetricConfig
from primal.eval.protocols import (ADAPT_PROTOCOLS, build_pose_distance, checkpoint_path, finite_or_none,
                                   load_adapted_models, run_action, run_target, select_initial_states)
from primal.io_utils import atomic_path
from primal.report.tables import data_label
from primal.rollout.factory import torch_device
from primal.stages.common import relative, tracked
from primal.stages.evaluation import print_summary, publish_report, settings_from_cfg


def action_states(cfg: DictConfig, labels: list[str], settings_of, root: Path):
    """The labelled test chunks (per label) and the protocol settings over them."""
    p = cfg.eval.action
    store = root / p.store_dir / "test"
    if not store.is_dir():
        raise SystemExit(f"{store}: no labelled test split (run `dvc repro prepare_actions`)")
    settings = settings_of({label: int(p.per_label) for label in labels})
    return select_initial_states(MotionStore(store), settings.subsets, settings.chunk, settings.seed,
                                 settings.selection), settings


def classifier_for(cfg: DictConfig, labels: list[str], root: Path):
    """The R-precision classifier (stage classifier) and its payload; its labels must be the adaptors'."""
    path = root / cfg.eval.action.classifier
    if not path.is_file():
        raise SystemExit(f"{path}: no action classifier for R-precision (run `dvc repro classifier`)")
    clf, payload = load_classifier(path)
    if list(payload["labels"]) != list(labels):
        raise SystemExit(f"{path}: classifier labels {payload['labels']} differ from the adaptors' {labels}")
    return clf, payload


def run(cfg: DictConfig, root: Path) -> None:
    """Stage ``evaluate_adapt@<protocol>``, or one gamma-sweep part with ``eval.sweep_out``; its MLflow run
    spans the whole evaluation (the stage's time in reports/stage_times.md)."""
    e = cfg.eval
    protocol = str(e.protocol)
    if protocol not in ADAPT_PROTOCOLS:
        raise SystemExit(f"eval.protocol must be one of {list(ADAPT_PROTOCOLS)} here, got {protocol!r}")
    if e.sweep_out is not None:
        if protocol != "action":
            raise SystemExit("eval.sweep_out: the gamma sweep is over the action protocol")
        gamma = float(e.action.gamma)
        with tracked(cfg, f"gamma_sweep/gamma_{gamma:g}", gamma=str(gamma)) as run_:
            m, _ = evaluate_adaptors(cfg, protocol, True, root)
            write_sweep_part(run_, cfg, m)
        return
    with tracked(cfg, f"evaluate/{protocol}", protocol=protocol) as run_:
        m, result = evaluate_adaptors(cfg, protocol, False, root)
        publish_report(run_, cfg, protocol, m, pd.DataFrame(result.per_sequence), result.traces, root)


def evaluate_adaptors(cfg: DictConfig, protocol: str, sweep: bool, root: Path):
    """The protocol on every method's adaptor (and the base row, unless ``sweep``): its metrics and result."""
    e = cfg.eval
    p = e[protocol]
    torch_device(str(e.device))
    torch.manual_seed(int(e.seed))
    metric_cfg = MetricConfig(**OmegaConf.to_container(e.metrics, resolve=True))
    a = e.ard
    pose_distance = build_pose_distance(MotionStore(root / e.store_dir / "train"), a.kind, a.max_poses, int(e.seed),
                                        a.joint_reduce, a.candidates, a.nrdf_path, str(e.device))
    base = checkpoint_path(root / e.model_dir, str(p.base))
    if not base.is_file():
        raise SystemExit(f"{base}: base checkpoint not found (run `dvc repro pretrain@{p.base}`)")
    methods = list(p.sweep_methods if sweep else p.methods)
    models, skipped, labels = load_adapted_models(methods, protocol, root / p.adaptor_dir, base, str(e.device),
                                                  e.num_steps, e.spacing, float(p.gamma), base_row=not sweep,
                                                  runtime=str(e.runtime))
    if protocol == "action":
        if not labels:
            raise SystemExit(f"no action adaptor found under {root / p.adaptor_dir} ({'; '.join(skipped.values())})")
        clf, clf_payload = classifier_for(cfg, labels, root)
        states, settings = action_states(cfg, labels, lambda subsets: settings_from_cfg(cfg, protocol, subsets), root)
        result = run_action(models, states, settings, metric_cfg, clf, labels, pose_distance, skipped)
        data = data_label(root / p.data_report)
        result.metrics["classifier"] = {"path": str(p.classifier), "config": clf_payload.get("config"),
                                        "metrics": clf_payload.get("metrics")}
    else:
        settings = settings_from_cfg(cfg, protocol)
        states = select_initial_states(MotionStore(root / e.store_dir / "test"), settings.subsets, settings.chunk,
                                       settings.seed, settings.selection)
        result = run_target(models, states, settings, metric_cfg, pose_distance, skipped)
        data = data_label(root / e.data_report)
    m = result.metrics
    m.update({"profile": cfg.profile_name, "data": data, "num_steps": e.num_steps, "spacing": e.spacing, "ema": True,
              "device": str(e.device), "runtime": str(e.runtime), "base_checkpoint": relative(base, root),
              "methods": methods})
    for s in m["models"].values():
        s["checkpoint"] = relative(s["checkpoint"], root)
    m["skipped"] = {k: v.replace(str(root) + "/", "") for k, v in m["skipped"].items()}
    return finite_or_none(m), result


def write_sweep_part(run, cfg: DictConfig, m: dict) -> None:
    """``<sweep_out>/gamma_<gamma>/metrics.json``, logged to this job's MLflow ``run`` (under the sweep's parent)."""
    gamma = float(cfg.eval.action.gamma)
    with atomic_path(Path(cfg.eval.sweep_out) / f"gamma_{gamma:g}") as tmp:
        tmp.mkdir()
        (tmp / "metrics.json").write_text(json.dumps(m, indent=2, sort_keys=True, default=str) + "\n")
    for name, s in m["models"].items():
        run.log_metrics({f"{name}.{k}": v for k, v in s.items() if isinstance(v, (int, float))})
    print_summary(m)
