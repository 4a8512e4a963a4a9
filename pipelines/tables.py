"""DVC stage `tables`: the paper's tables from the evaluation metric files.

    python pipelines/tables.py profile=cpu

Reads ``reports/eval/{realism,impulses,cbg}/metrics.json``, the data report and the study's BPR
(``reports/study/bpr.json`` from stage study_score, when it exists); writes
``reports/tables/{table1_realism,table2_impulses,cbg_control}.{md,csv,tex}`` (our numbers, the
paper's in adjacent columns, the ground-truth row, a caption with profile / data / checkpoints /
sampler steps and every departure of each model's training config, ``models/<name>/config.yaml``,
from the paper profile's) and ``reports/tables/figures/*_bars.png``; logs them to MLflow.
"""
from __future__ import annotations

import json

import hydra
from hydra import compose
from omegaconf import DictConfig, OmegaConf

from common import ROOT, tracked

from primal.models.registry import model_kind  # noqa: E402
from primal.report.tables import TABLE_NAMES, data_label, render_tables, setting_deviations  # noqa: E402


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


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    t = cfg.eval.tables
    metrics = {}
    for protocol in t.protocols:
        path = ROOT / t.eval_dir / protocol / "metrics.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no metrics for protocol {protocol!r} (run `dvc repro evaluate@{protocol}`)")
        metrics[protocol] = json.loads(path.read_text())
    data = data_label(ROOT / cfg.eval.data_report)
    profiles = {m.get("profile") for m in metrics.values()}
    if len(profiles) > 1:
        raise ValueError(f"metric files come from different profiles {sorted(map(str, profiles))}: re-run evaluate")
    profile = profiles.pop() or cfg.profile_name
    deviations = model_deviations(list(cfg.eval.models), ROOT / cfg.eval.model_dir)
    bpr_path = ROOT / cfg.study.score.out
    bpr = json.loads(bpr_path.read_text()) if bpr_path.is_file() else None
    bpr_reason = None if bpr else f"no study scored: {cfg.study.score.out} not found"
    with tracked(cfg, "tables", data=data) as run:
        paths = render_tables(metrics, ROOT / t.out_dir, data=data, profile=profile,
                              ard_scale=float(cfg.eval.ard.report_scale), deviations=deviations,
                              bpr=bpr, bpr_reason=bpr_reason)
        for files in paths.values():
            for p in files.values():
                run.log_artifact(p, "tables")
    for protocol, files in paths.items():
        print(f"{TABLE_NAMES[protocol]}: " + ", ".join(str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p)
                                                   for p in files.values()))
    print((ROOT / t.out_dir / f"{TABLE_NAMES[next(iter(paths))]}.md").read_text())


if __name__ == "__main__":
    main()
