"""Stage ``tables``: the paper's tables from the evaluation metric files.

    python pipelines/tables.py profile=cpu

Reads ``reports/eval/{realism,impulses,cbg,action,target}/metrics.json``, the data report and the
study's BPR (``reports/study/bpr.json`` from stage study_score, when it exists); writes
``reports/tables/{table1_realism,table2_impulses,cbg_control,table3_action,target_reaching}.{md,csv,tex}``
(the adaptation tables: primal.report.adapt_tables; the adaptors' departures from their
``models/adapt/<variant>/config.yaml``) (our numbers, the
paper's in adjacent columns, the ground-truth row, a caption with profile / data / checkpoints /
sampler steps and every departure of each model's training config, ``models/<name>/config.yaml``,
from the paper profile's) and ``reports/tables/figures/*_bars.png``; logs them to MLflow.
"""
from __future__ import annotations

import json
from pathlib import Path

from hydra import compose
from omegaconf import DictConfig, OmegaConf

from primal.models.registry import model_kind
from primal.report.adapt_tables import ADAPT_SETTING_KEYS, ADAPT_TABLES
from primal.report.figures import plot_metric_bars
from primal.report.tables import TABLE_NAMES, data_label, render_tables, setting_deviations
from primal.stages.common import tracked


def model_deviations(names, model_dir) -> dict[str, list[str]]:
    """Per model: its training config (``<model_dir>/<name>/config.yaml``, written by pretrain) against
    the same model and horizon under ``profile=paper``."""
    out = {}
    for name in names:
        path = model_dir / name / "config.yaml"
        if not path.is_file():
            continue
        ours = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
        kind = ours["model"]["kind"]
        paper = OmegaConf.to_container(compose(config_name="config", overrides=[
            "profile=paper", f"model={kind}", f"data.horizon={ours['data']['horizon']}"]), resolve=True)
        if model_kind(kind).baseline:  # the baselines train as published: these switches do not apply to them
            for cfg in (ours, paper):
                cfg["train"].pop("normalize", None)
                cfg["train"].pop("self_seed", None)
        out[name] = setting_deviations(ours, paper)
    return out


def adaptor_deviations(methods, control: str, adaptor_dir, base: list[str]) -> dict[str, list[str]]:
    """Per method: its adaptation settings (``<adaptor_dir>/<method>_<control>/config.yaml``) against
    the paper profile's, then the base model's own departures (``base``)."""
    out = {}
    for method in methods:
        path = adaptor_dir / f"{method}_{control}" / "config.yaml"
        if not path.is_file():
            continue
        ours = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
        paper = OmegaConf.to_container(compose(config_name="adaptation", overrides=[
            "profile=paper", f"adapt.method={method}", f"adapt.control={control}"]), resolve=True)
        out[method] = [f"adaptation {d}" for d in setting_deviations(ours, paper, ADAPT_SETTING_KEYS)] + \
            [f"base {d}" for d in base]
    return out


def adapt_tables(cfg: DictConfig, tracked_run, root: Path) -> list:
    """``reports/tables/{table3_action,target_reaching}.{md,csv,tex}`` and their bar figures."""
    t, paths = cfg.eval.tables, []
    for protocol in t.adapt_protocols:
        path = root / t.eval_dir / protocol / "metrics.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no metrics for protocol {protocol!r} "
                                    f"(run `dvc repro evaluate_adapt@{protocol}`)")
        m = json.loads(path.read_text())
        p = cfg.eval[protocol]
        base = model_deviations([str(p.base)], root / cfg.eval.model_dir).get(str(p.base), [])
        deviations = adaptor_deviations(list(p.methods), protocol, root / p.adaptor_dir, base)
        table = ADAPT_TABLES[protocol](m, m.get("data"), m.get("profile"), float(cfg.eval.ard.report_scale),
                                       deviations)
        files = table.write(root / t.out_dir)
        files["png"] = root / t.out_dir / "figures" / f"{table.name}_bars.png"
        plot_metric_bars(m, files["png"], f"{table.title} — {m.get('profile')} profile, {m.get('data')}")
        for f in files.values():
            tracked_run.log_artifact(f, "tables")
        paths.append(files)
    return paths


def run(cfg: DictConfig, root: Path) -> None:
    """Stage ``tables``: every table, its figure and its MLflow artifacts."""
    t = cfg.eval.tables
    metrics = {}
    for protocol in t.protocols:
        path = root / t.eval_dir / protocol / "metrics.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no metrics for protocol {protocol!r} (run `dvc repro evaluate@{protocol}`)")
        metrics[protocol] = json.loads(path.read_text())
    data = data_label(root / cfg.eval.data_report)
    profiles = {m.get("profile") for m in metrics.values()}
    if len(profiles) > 1:
        raise ValueError(f"metric files come from different profiles {sorted(map(str, profiles))}: re-run evaluate")
    profile = profiles.pop() or cfg.profile_name
    deviations = model_deviations(list(cfg.eval.models), root / cfg.eval.model_dir)
    bpr_path = root / cfg.study.score.out
    bpr = json.loads(bpr_path.read_text()) if bpr_path.is_file() else None
    bpr_reason = None if bpr else f"no study scored: {cfg.study.score.out} not found"
    with tracked(cfg, "tables", data=data) as tracked_run:
        paths = render_tables(metrics, root / t.out_dir, data=data, profile=profile,
                              ard_scale=float(cfg.eval.ard.report_scale), deviations=deviations,
                              bpr=bpr, bpr_reason=bpr_reason)
        for files in paths.values():
            for p in files.values():
                tracked_run.log_artifact(p, "tables")
        extra = adapt_tables(cfg, tracked_run, root)
    for protocol, files in paths.items():
        print(f"{TABLE_NAMES[protocol]}: " + ", ".join(str(p.relative_to(root)) if p.is_relative_to(root) else str(p)
                                                   for p in files.values()))
    for files in extra:
        print(f"{files['md'].stem}: " + ", ".join(str(p.relative_to(root)) if p.is_relative_to(root) else str(p)
                                                 for p in files.values()))
    print((root / t.out_dir / f"{TABLE_NAMES[next(iter(paths))]}.md").read_text())
