"""DVC stages `evaluate@<protocol>-<model>` and `gather@<protocol>` (realism | impulses | cbg):
the docs/evaluation.md protocols, one model per run, gathered into one report per protocol.

    python pipelines/evaluate.py profile=cpu eval.protocol=realism                   # every model, one report
    python pipelines/evaluate.py profile=cpu eval.protocol=realism eval.part=dip     # one model's part
    python pipelines/evaluate.py profile=cpu eval.protocol=realism eval.gather=true  # the parts -> the report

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
import hydra
from omegaconf import DictConfig, OmegaConf

from common import ROOT, save_config, tracked

import pandas as pd  # noqa: E402
import torch  # noqa: E402

from primal.data.store import MotionStore  # noqa: E402
from primal.eval.metrics import MetricConfig  # noqa: E402
from primal.eval.protocols import (GROUND_TRUTH, ProtocolSettings, build_pose_distance, finite_or_none, load_models,  # noqa: E402
                                   merge_metrics, run_protocol, select_initial_states, traces_from_table,
                                   traces_table)
from primal.eval.protocols.settings import CBG_KEYS  # noqa: E402
from primal.io_utils import atomic_path  # noqa: E402
from primal.report.tables import data_label, plot_metric_bars, plot_traces  # noqa: E402
from primal.rollout.factory import torch_device  # noqa: E402
from primal.rollout.impulses import load_impulses  # noqa: E402


def settings_from_cfg(cfg: DictConfig, protocol: str, subsets: dict | None = None) -> ProtocolSettings:
    """``conf/eval``'s settings of ``protocol``; ``subsets``: initial states per subset, when not
    the protocol's own (the action protocol's come from the labels)."""
    e = cfg.eval
    p = e[protocol]
    extra = {}
    if protocol == "impulses":
        extra = {"impulse_names": list(p.names)}
    elif protocol == "cbg":
        extra = {k: (list(p[k]) if k in ("directions_deg", "speeds") else p[k]) for k in CBG_KEYS}
    elif protocol == "action":
        extra = {"gamma": p.gamma}
    elif protocol == "target":
        extra = {"gamma": p.gamma, "directions_deg": list(p.directions_deg), "distances": list(p.distances),
                 "success_radius": p.success_radius}
    return ProtocolSettings(protocol=protocol, subsets=subsets or OmegaConf.to_container(p.subsets),
                            num_frames=p.num_frames, chunk_frames=p.chunk_frames, seed=e.seed, batch_size=e.batch_size,
                            betas_std=e.betas_std, num_betas=e.num_betas, selection=e.selection, gt_floor=e.gt_floor,
                            device=str(e.device), **extra)


def protocols_of(value) -> list[str]:
    """``eval.protocol``: one name (the DVC stages) or a list / comma-separated names (by hand)."""
    names = [value] if isinstance(value, str) else list(value)
    names = [n.strip() for x in names for n in str(x).split(",") if n.strip()]
    bad = [n for n in names if n not in ("realism", "impulses", "cbg")]
    if bad or not names:
        raise ValueError(f"eval.protocol must be realism, impulses or cbg (or a list of them), got {value!r}")
    return names


def _relative(path: str) -> str:
    p = Path(path)
    return str(p.relative_to(ROOT)) if p.is_absolute() and p.is_relative_to(ROOT) else str(path)


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    e = cfg.eval
    protocols = protocols_of(e.protocol)
    if e.gather:
        for protocol in protocols:
            gather(cfg, protocol)
        return
    torch_device(str(e.device))
    torch.manual_seed(int(e.seed))
    metric_cfg = MetricConfig(**OmegaConf.to_container(e.metrics, resolve=True))
    store = ROOT / e.store_dir
    test, train = MotionStore(store / "test"), MotionStore(store / "train")
    a = e.ard
    pose_distance = build_pose_distance(train, a.kind, a.max_poses, int(e.seed), a.joint_reduce, a.candidates,
                                        a.nrdf_path, str(e.device))
    names = [str(e.part)] if e.part else list(e.models)
    models, skipped = load_models(names, ROOT / e.model_dir, str(e.device), e.num_steps,
                                  OmegaConf.to_container(e.model_num_steps), e.spacing, e.ema,
                                  OmegaConf.to_container(e.rollout_overrides), e.skip_missing or bool(e.part))
    if not models and not e.part:
        raise FileNotFoundError(f"no checkpoint found for any of {names} under {ROOT / e.model_dir} "
                                f"({'; '.join(skipped.values())})")
    for protocol in protocols:
        evaluate(cfg, protocol, test, models, skipped, metric_cfg, pose_distance)


def evaluate(cfg: DictConfig, protocol: str, test: MotionStore, models, skipped, metric_cfg, pose_distance) -> None:
    """One protocol on ``models``: a part (``eval.part``) or the whole report."""
    e = cfg.eval
    settings = settings_from_cfg(cfg, protocol)
    states = select_initial_states(test, settings.subsets, settings.chunk, settings.seed, settings.selection)
    impulses = load_impulses(ROOT / e.impulses.file) if protocol == "impulses" else None
    result = run_protocol(models, states, settings, metric_cfg, pose_distance, impulses, skipped)
    m = result.metrics
    m.update({"profile": cfg.profile_name, "data": data_label(ROOT / e.data_report),
              "num_steps": e.num_steps, "spacing": e.spacing, "ema": bool(e.ema), "device": str(e.device),
              "store": str(e.store_dir)})
    for s in [*m["models"].values(), *m.get("unguided", {}).values()]:
        s["checkpoint"] = _relative(s["checkpoint"])
    m["skipped"] = {k: v.replace(str(ROOT) + "/", "") for k, v in m["skipped"].items()}
    m = finite_or_none(m)
    per_sequence = pd.DataFrame(result.per_sequence)
    if not e.part:
        write_report(cfg, protocol, m, per_sequence, result.traces)
        return
    with atomic_path(part_dir(cfg, protocol, str(e.part))) as tmp:
        tmp.mkdir()
        _write_tables(tmp, m, per_sequence, traces_table(result.traces))
    _print_summary(m)


def part_dir(cfg: DictConfig, protocol: str, model: str) -> Path:
    return ROOT / cfg.eval.out_dir / "parts" / protocol / model


def gather(cfg: DictConfig, protocol: str) -> None:
    """The parts of ``eval.models`` -> one report (ground-truth rows and curves taken once)."""
    parts, sequences, curves = [], [], {}
    for name in cfg.eval.models:
        d = part_dir(cfg, protocol, str(name))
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
    write_report(cfg, protocol, m, rows, curves)


def _write_tables(out: Path, m: dict, per_sequence: pd.DataFrame, traces: pd.DataFrame) -> None:
    (out / "metrics.json").write_text(json.dumps(m, indent=2, sort_keys=True, default=str) + "\n")
    per_sequence.to_csv(out / "per_sequence.csv", index=False)
    traces.to_csv(out / "traces.csv", index=False)


def write_report(cfg: DictConfig, protocol: str, m: dict, per_sequence: pd.DataFrame, curves: dict) -> None:
    """``reports/eval/<protocol>/``: the metric files, the figures and the config, at once; MLflow."""
    e = cfg.eval
    metric_cfg = MetricConfig(**OmegaConf.to_container(e.metrics, resolve=True))
    out_dir = ROOT / e.out_dir / protocol
    with tracked(cfg, f"evaluate/{protocol}", protocol=protocol) as run:
        with atomic_path(out_dir) as tmp:
            tmp.mkdir()
            _write_tables(tmp, m, per_sequence, traces_table(curves))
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
    _print_summary(m)


def _print_summary(m: dict) -> None:
    keys = ("asr", "ancr", "ard", "velocity_error", "facing_error_deg", "r_precision", "target_error", "reached")
    print(f"{m['protocol']}: {m['initial_states']['total']} initial states, {m['num_frames']} frames "
          f"({m['profile']} profile, {m['data']})")
    for name, s in {**m["models"], "ground_truth": m["ground_truth"]}.items():
        vals = "  ".join(f"{k}={s[k]:.4f}" for k in keys if s.get(k) is not None)
        print(f"  {name:16s} n={s['num_sequences']:4d}  {vals}")
    for name, why in m["skipped"].items():
        print(f"  {name:16s} skipped: {why}")


if __name__ == "__main__":
    main()
