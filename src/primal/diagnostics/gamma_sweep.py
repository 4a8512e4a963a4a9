"""Diagnostic ``gamma_sweep`` (DVC stage): R-precision and realism of the action adaptor against the CFG scale gamma.

    python pipelines/gamma_sweep.py                       # eval.action.sweep_gammas, sweep_methods

A Hydra multirun of pipelines/evaluate_adapt.py over ``eval.action.gamma`` (the joblib launcher;
every job an MLflow run under one parent, the sweep callback), each job the action protocol of
``eval.action.sweep_methods`` at one gamma (0 = the frozen base model, 1 = the adaptor, > 1
extrapolates). The jobs' metrics are gathered into ``<eval.action.sweep_dir>/gamma_sweep.{md,csv,tex,json,png}``
(``reports/diagnostics/gamma_sweep``), written at once. The calling run's overrides are passed on to every job.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig

from primal.diagnostics.outputs import write_outputs
from primal.report.figures import plot_gamma_sweep
from primal.report.tables import Table, label, notes
from primal.stages.common import tracked

COLUMNS = ["gamma", "method", "r_precision", "asr", "ancr", "ard", "num_sequences"]


def run_sweep(root: Path, overrides: Sequence[str], gammas: list[float], tmp: Path) -> dict[float, dict]:
    """One multirun job of ``pipelines/evaluate_adapt.py`` per gamma (with the calling run's
    ``overrides``) -> {gamma: that job's metrics}."""
    forwarded = [o for o in overrides if not o.startswith(("eval.protocol=", "eval.sweep_out="))]
    cmd = [sys.executable, str(root / "pipelines/evaluate_adapt.py"), "-m", *forwarded, "eval.protocol=action",
           f"eval.sweep_out={tmp / 'parts'}", "eval.action.gamma=" + ",".join(f"{g:g}" for g in gammas),
           f"hydra.sweep.dir={tmp / 'hydra'}"]
    subprocess.run(cmd, check=True, cwd=root)
    return {g: json.loads((tmp / "parts" / f"gamma_{g:g}" / "metrics.json").read_text()) for g in gammas}


def sweep_rows(parts: dict[float, dict]) -> list[dict]:
    rows = []
    for g, m in parts.items():
        for name, s in m["models"].items():
            rows.append({"gamma": g, "method": name, **{k: s.get(k) for k in COLUMNS[2:]},
                         **{f"r_precision_{a}": v.get("r_precision") for a, v in s.get("by_action", {}).items()}})
    return rows


def sweep_table(rows: list[dict], m: dict, ard_scale: float) -> Table:
    labels = list(m.get("labels", []))
    cols = ["γ", "Method", "R-prec. ↑", *[f"R-prec. {a}" for a in labels], "ASR ↓", "ANCR ↑", "ARD ×1e-3 ↓ (ours)",
            "N"]
    fmts = [".2f", "", ".3f", *[".2f"] * len(labels), ".3f", ".3f", ".3f", "d"]
    body = [[r["gamma"], label(r["method"]), r["r_precision"], *[r.get(f"r_precision_{a}") for a in labels], r["asr"],
             r["ancr"], None if r["ard"] is None else r["ard"] * ard_scale, r["num_sequences"]] for r in rows]
    caption = (f"Profile: {m.get('profile')}; data: {m.get('data')}; base model: {m.get('base_checkpoint')}; "
               f"the action protocol (Tab. 3: {m['initial_states']['total']} initial states x {len(labels)} actions, "
               f"{m.get('num_frames')} frames, K = {m.get('num_steps')}) at each classifier-free guidance scale γ: "
               f"x0 = x0(w=0) + γ (x0(w=1) - x0(w=0)); γ = 0 is the frozen base model, 1 the adaptor (the paper's "
               f"evaluation setting), > 1 extrapolates; one Hydra multirun job per γ, grouped under one MLflow "
               f"parent run; "
               f"R-precision: top-1 of the action classifier against the asked action.")
    return Table("gamma_sweep", "CFG scale sweep of the action adaptor", cols, body, fmts, caption,
                 notes(m, m.get("data"), m.get("profile")))


def run(cfg: DictConfig, root: Path, overrides: Sequence[str] = ()) -> None:
    """Stage ``gamma_sweep``: the multirun, then its table, JSON and figure -> ``eval.action.sweep_dir``.
    ``overrides``: the calling run's Hydra overrides, passed on to every job."""
    p = cfg.eval.action
    gammas = [float(g) for g in p.sweep_gammas]
    out_dir = Path(root) / p.sweep_dir
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out_dir.parent, prefix=".gamma_sweep.") as tmp:
        parts = run_sweep(Path(root), overrides, gammas, Path(tmp))
    rows, last = sweep_rows(parts), parts[gammas[-1]]
    table = sweep_table(rows, last, float(cfg.eval.ard.report_scale))
    with tracked(cfg, "gamma_sweep/report", gammas=",".join(f"{g:g}" for g in gammas)) as run_:
        title = table.title + f" ({cfg.profile_name} profile, {last.get('data')})"
        write_outputs(out_dir, run_, "gamma_sweep", tables=[table],
                      documents={"gamma_sweep.json": {"profile": cfg.profile_name, "data": last.get("data"),
                                                      "gammas": gammas, "rows": rows}},
                      extra=lambda tmp: plot_gamma_sweep(rows, tmp / "gamma_sweep.png", title),
                      log=[f"gamma_sweep.{ext}" for ext in ("md", "csv", "json", "png")])
    print(f"gamma_sweep: {out_dir}")
    print((out_dir / "gamma_sweep.md").read_text())
