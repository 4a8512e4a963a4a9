"""Stages ``evaluate@<protocol>-<model>`` and ``gather@<protocol>`` (realism | impulses | cbg): the
docs/evaluation.md protocols, one model per run, gathered into one report per protocol.

A part (``reports/eval/parts/<protocol>/<model>/``: ``metrics.json``, ``per_sequence.csv``,
``traces.csv``) holds one model's rows and the ground truth; so changing one model re-runs only its
own parts. The report (``reports/eval/<protocol>/``): ``metrics.json`` (per-model and ground-truth
means, counts, the metric thresholds and protocol settings), ``per_sequence.csv``, ``traces.csv``
(per-frame curves for `dvc plots`), ``foot_height.png``, ``speed.png``, ``metrics.png`` and the
resolved ``config.yaml``, written at once (one atomic directory swap) and logged to MLflow.
"""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import torch
from omegaconf import DictConfig, OmegaConf

from primal.data.store import MotionStore
from primal.eval.metrics import MetricConfig
from primal.eval.protocols import (GROUND_TRUTH, ProtocolSettings, build_pose_distance, finite_or_none, load_models,
                                   merge_metrics, run_protocol, select_initial_states, traces_from_table,
                                   traces_table)
from primal.eval.protocols.settings import SETTINGS, protocol_settings
from primal.io_utils import atomic_path
from primal.report.figures import plot_metric_bars, plot_traces
from primal.report.tables import data_label
from primal.rollout.factory import torch_device
from primal.rollout.impulses import load_impulses
from primal.stages.common import relative, save_config, tracked


def settings_from_cfg(cfg: DictConfig, protocol: str, subsets: dict | None = None) -> ProtocolSettings:
    """``conf/eval``'s settings of ``protocol``: its own dataclass (``primal.eval.protocols.SETTINGS``),
    the shared fields from ``eval``, its own from ``eval.<protocol>`` (keys named as the fields, but
    ``names`` for ``impulse_names``; a key left out keeps the dataclass default). ``subsets``: initial
    states per subset, when not the protocol's own (the action protocol's come from the labels)."""
    e = cfg.eval
    p = e[protocol]
    plain = lambda v: OmegaConf.to_container(v, resolve=True) if OmegaConf.is_config(v) else v  # noqa: E731
    own = {f: plain(p[key]) for f, key in SETTINGS[protocol].config_keys().items() if key in p}
    return protocol_settings(protocol, subsets=subsets or OmegaConf.to_container(p.subsets),
                             num_frames=p.num_frames, chunk_frames=p.chunk_frames, seed=e.seed,
                             batch_size=e.batch_size, betas_std=e.betas_std, num_betas=e.num_betas,
                             selection=e.selection, gt_floor=e.gt_floor, device=str(e.device), **own)


def protocols_of(value) -> list[str]:
    """``eval.protocol``: one name (the DVC stages) or a list / comma-separated names (by hand)."""
    names = [value] if isinstance(value, str) else list(value)
    names = [n.strip() for x in names for n in str(x).split(",") if n.strip()]
    bad = [n for n in names if n not in ("realism", "impulses", "cbg")]
    if bad or not names:
        raise ValueError(f"eval.protocol must be realism, impulses or cbg (or a list of them), got {value!r}")
    return names


def run(cfg: DictConfig, root: Path) -> None:
    """Stage ``evaluate`` / ``gather``: the protocols of ``eval.protocol``, a part or the whole report."""
    e = cfg.eval
    protocols = protocols_of(e.protocol)
    if e.gather:
        for protocol in protocols:
            gather(cfg, protocol, root)
        return
    if e.part:  # a DVC stage evaluate@<model> (its protocols): a run of its own (timed in reports/stage_times.md)
        with tracked(cfg, f"evaluate/{e.part}", part=str(e.part), protocols=",".join(protocols)):
            evaluate_models(cfg, protocols, root)
    else:
        evaluate_models(cfg, protocols, root)


def evaluate_models(cfg: DictConfig, protocols: list[str], root: Path) -> None:
    """The protocols on ``eval.part`` or on every model of ``eval.models``."""
    e = cfg.eval
    torch_device(str(e.device))
    torch.manual_seed(int(e.seed))
    metric_cfg = MetricConfig(**OmegaConf.to_container(e.metrics, resolve=True))
    store = root / e.store_dir
    test, train = MotionStore(store / "test"), MotionStore(store / "train")
    a = e.ard
    pose_distance = build_pose_distance(train, a.kind, a.max_poses, int(e.seed), a.joint_reduce, a.candidates,
                                        a.nrdf_path, str(e.device))
    names = [str(e.part)] if e.part else list(e.models)
    models, skipped = load_models(names, root / e.model_dir, str(e.device), e.num_steps,
                                  OmegaConf.to_container(e.model_num_steps), e.spacing, e.ema,
                                  OmegaConf.to_container(e.rollout_overrides), e.skip_missing or bool(e.part),
                                  runtime=str(e.runtime))
    if not models and not e.part:
        raise FileNotFoundError(f"no checkpoint found for any of {names} under {root / e.model_dir} "
                                f"({'; '.join(skipped.values())})")
    for protocol in protocols:
        evaluate(cfg, protocol, test, models, skipped, metric_cfg, pose_distance, root)


def evaluate(cfg: DictConfig, protocol: str, test: MotionStore, models, skipped, metric_cfg, pose_distance,
             root: Path) -> None:
    """One protocol on ``models``: a part (``eval.part``) or the whole report."""
    e = cfg.eval
    settings = settings_from_cfg(cfg, protocol)
    states = select_initial_states(test, settings.subsets, settings.chunk, settings.seed, settings.selection)
    impulses = load_impulses(root / e.impulses.file) if protocol == "impulses" else None
    result = run_protocol(models, states, settings, metric_cfg, pose_distance, impulses, skipped)
    m = result.metrics
    m.update({"profile": cfg.profile_name, "data": data_label(root / e.data_report),
              "num_steps": e.num_steps, "spacing": e.spacing, "ema": bool(e.ema), "device": str(e.device),
              "runtime": str(e.runtime),
              "store": str(e.store_dir)})
    for s in [*m["models"].values(), *m.get("unguided", {}).values()]:
        s["checkpoint"] = relative(s["checkpoint"], root)
    m["skipped"] = {k: v.replace(str(root) + "/", "") for k, v in m["skipped"].items()}
    m = finite_or_none(m)
    per_sequence = pd.DataFrame(result.per_sequence)
    if not e.part:
        write_report(cfg, protocol, m, per_sequence, result.traces, root)
        return
    with atomic_path(part_dir(cfg, protocol, str(e.part), root)) as tmp:
        tmp.mkdir()
        write_tables(tmp, m, per_sequence, traces_table(result.traces))
    print_summary(m)


def part_dir(cfg: DictConfig, protocol: str, model: str, root: Path) -> Path:
    """Where one model's part of a protocol lives."""
    return root / cfg.eval.out_dir / "parts" / protocol / model


def gather(cfg: DictConfig, protocol: str, root: Path) -> None:
    """The parts of ``eval.models`` -> one report (ground-truth rows and curves taken once)."""
    parts, sequences, curves = [], [], {}
    for name in cfg.eval.models:
        d = part_dir(cfg, protocol, str(name), root)
        if not (d / "metrics.json").is_file():
            raise FileNotFoundError(f"{d}/metrics.json: no {protocol} evaluation of {name} "
                                    f"(run `dvc repro evaluate@{protocol}-{name}`)")
        parts.append(json.loads((d / "metrics.json").read_text()))
        sequences.append(pd.read_csv(d / "per_sequence.csv"))
        curves.update(traces_from_table(pd.read_csv(d / "traces.csv")))
    m = merge_metrics(parts, [str(n) for n in cfg.eval.models])
    gt = sequences[0]["row"] == GROUND_TRUTH  # every part scores the same ground truth: keep it once, last
    rows = pd.concat([s[s["row"] != GROUND_TRUTH] for s in sequences] + [sequences[0][gt]], ignore_index=True)
    curves[GROUND_TRUTH] = curves.pop(GROUND_TRUTH)
    write_report(cfg, protocol, m, rows, curves, root)


def write_tables(out: Path, m: dict, per_sequence: pd.DataFrame, traces: pd.DataFrame) -> None:
    """A protocol's ``metrics.json``, ``per_sequence.csv`` and ``traces.csv`` in ``out``."""
    (out / "metrics.json").write_text(json.dumps(m, indent=2, sort_keys=True, default=str) + "\n")
    per_sequence.to_csv(out / "per_sequence.csv", index=False)
    traces.to_csv(out / "traces.csv", index=False)


def write_report(cfg: DictConfig, protocol: str, m: dict, per_sequence: pd.DataFrame, curves: dict,
                 root: Path) -> None:
    """``reports/eval/<protocol>/`` in an MLflow run of its own (:func:`publish_report`)."""
    with tracked(cfg, f"evaluate/{protocol}", protocol=protocol) as run:
        publish_report(run, cfg, protocol, m, per_sequence, curves, root)


def publish_report(run, cfg: DictConfig, protocol: str, m: dict, per_sequence: pd.DataFrame, curves: dict,
                   root: Path) -> None:
    """``reports/eval/<protocol>/``: the metric files, the figures and the config, at once; logged to ``run``."""
    e = cfg.eval
    metric_cfg = MetricConfig(**OmegaConf.to_container(e.metrics, resolve=True))
    out_dir = root / e.out_dir / protocol
    with atomic_path(out_dir) as tmp:
        tmp.mkdir()
        write_tables(tmp, m, per_sequence, traces_table(curves))
        title = f"{protocol} ({cfg.profile_name} profile, {m['data']})"
        plot_traces(curves, "foot_height", tmp / "foot_height.png", title, metric_cfg.fps,
                    ylabel="lower foot height (m)", reference=metric_cfg.contact_height)
        plot_traces(curves, "speed", tmp / "speed.png", title, metric_cfg.fps,
                    ylabel="pelvis horizontal speed (m/s)",
                    goals=m.get("conditions", {}).get("speeds") if protocol == "cbg" else None)
        plot_metric_bars(m, tmp / "metrics.png", title)
        save_config(cfg, tmp / "config.yaml")
    for name, s in {**m["models"], "ground_truth": m["ground_truth"],
                    **{f"{k}_unguided": v for k, v in m.get("unguided", {}).items()}}.items():
        run.log_metrics({f"{name}.{k}": v for k, v in s.items() if isinstance(v, (int, float, dict))})
    run.set_tags({"skipped_models": ",".join(m["skipped"]) or "none", "data": m["data"]})
    for f in ("metrics.json", "per_sequence.csv", "traces.csv", "foot_height.png", "speed.png", "metrics.png"):
        run.log_artifact(out_dir / f, f"eval/{protocol}")
    print_summary(m)


def print_summary(m: dict) -> None:
    """A protocol's means per model, one line each, on stdout."""
    keys = ("asr", "ancr", "ard", "velocity_error", "facing_error_deg", "r_precision", "target_error", "reached")
    print(f"{m['protocol']}: {m['initial_states']['total']} initial states, {m['num_frames']} frames "
          f"({m['profile']} profile, {m['data']})")
    for name, s in {**m["models"], "ground_truth": m["ground_truth"]}.items():
        vals = "  ".join(f"{k}={s[k]:.4f}" for k in keys if s.get(k) is not None)
        print(f"  {name:16s} n={s['num_sequences']:4d}  {vals}")
    for name, why in m["skipped"].items():
        print(f"  {name:16s} skipped: {why}")
