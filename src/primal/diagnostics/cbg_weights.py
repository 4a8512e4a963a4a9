"""Diagnostic ``cbg_weights`` (DVC stage): how CBG's control errors depend on the guidance weight and on K.

    python pipelines/cbg_weights.py profile=cpu
    python pipelines/cbg_weights.py profile=cpu 'diagnostics.cbg_weights.w_move=[0,50]' 'diagnostics.cbg_weights.num_steps=[10]'

For every model of ``diagnostics.cbg_weights.models``, every K of ``num_steps`` and every movement
weight of ``w_move`` (the facing weight is ``facing_ratio`` x w_move, the release's 25 / 50), the
CBG protocol of ``eval.cbg`` (same initial states, goals, seed and metrics as stage evaluate@cbg)
is rolled out with gradient guidance; w_move = 0 is the unguided reference. A setting whose rollout
runs away is kept as a row marked "diverged" (the rollout's error is in the JSON). Writes
``reports/diagnostics/cbg_weights/cbg_weights.{md,csv,tex,json}`` at once and logs them to MLflow.
The release weights (50 / 25) assume a model that listens to the noisy input x_t: a weight that
helps one checkpoint can blow up another, so rerun this diagnostic for every checkpoint you guide.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from omegaconf import DictConfig

from primal.diagnostics.context import make_context
from primal.diagnostics.outputs import write_outputs
from primal.eval.protocols import finite_or_none, run_cbg
from primal.report.tables import Table, label
from primal.stages.common import tracked
from primal.stages.evaluation import settings_from_cfg


def weights_table(rows: list[dict], speeds: list[str], caption: str, notes: list[str]) -> Table:
    cols = (["Model", "K", "w_move", "w_facing"] + [f"Vel. err. @{s} m/s ↓" for s in speeds] +
            ["Vel. err. (all) ↓", "Facing err. (deg) ↓", "ASR ↓", "ANCR ↑", "N", "Rollout"])
    fmts = ["", "d", "g", "g"] + [".3f"] * len(speeds) + [".3f", ".1f", ".3f", ".3f", "d", ""]
    body = [[label(r["model"]), r["num_steps"], r["w_move"], r["w_facing"]] +
            [r["by_speed"].get(s) for s in speeds] +
            [r["velocity_error"], r["facing_error_deg"], r["asr"], r["ancr"], r["num_sequences"],
             "diverged (stopped)" if r["diverged"] else "ok"] for r in rows]
    return Table("cbg_weights", "Classifier-based guidance: control error vs weight and denoising steps",
                 cols, body, fmts, caption, notes)


def run(cfg: DictConfig, root: Path) -> None:
    """Stage ``cbg_weights``: models x K x w_move -> ``diagnostics.cbg_weights.out_dir``."""
    e, d = cfg.eval, cfg.diagnostics.cbg_weights
    base = replace(settings_from_cfg(cfg, "cbg"), unguided_reference=False, guidance_mode="gradient")  # its weights
    ctx = make_context(cfg, root, base.subsets, base.chunk)
    rows, ckpts = [], {}
    with tracked(cfg, "cbg_weights") as run_:
        for k in d.num_steps:
            models = ctx.load_models(d.models, int(k))
            for w in d.w_move:
                settings = replace(base, w_move=float(w), w_facing=float(w) * float(d.facing_ratio))
                result = run_cbg(models, ctx.states, settings, ctx.metric_cfg)
                for m in models:
                    ckpts[m.name] = ctx.relative(m.checkpoint)
                    diverged = result.metrics["diverged"].get(m.name)
                    s = result.metrics["models"].get(m.name, {})
                    row = {"model": m.name, "num_steps": int(k), "w_move": settings.w_move,
                           "w_facing": settings.w_facing, "num_sequences": s.get("num_sequences"),
                           "by_speed": {sp: v["velocity_error"] for sp, v in s.get("by_speed", {}).items()},
                           **{key: s.get(key) for key in ("velocity_error", "facing_error_deg", "asr", "ancr")},
                           "diverged": diverged}
                    rows.append(row)
                    if diverged:
                        print(f"{m.name:14s} K={k:2d} w_move={w:6g}: {diverged}", flush=True)
                        continue
                    print(f"{m.name:14s} K={k:2d} w_move={w:6g}: velocity error {row['velocity_error']:.3f} m/s, "
                          f"facing {row['facing_error_deg']:.1f} deg, ASR {row['asr']:.3f}", flush=True)
                    run_.log_metrics({f"{m.name}.K{k}.w{w:g}.velocity_error": row["velocity_error"],
                                      f"{m.name}.K{k}.w{w:g}.facing_error_deg": row["facing_error_deg"]})
        speeds = [f"{s:g}" for s in base.speeds]
        caption = (f"Profile: {ctx.setting}; data: {ctx.data}; checkpoints: "
                   + ", ".join(f"{label(n)}: {p}" for n, p in ckpts.items())
                   + f" (EMA: {bool(e.ema)}); {len(ctx.states)} initial states x directions {list(base.directions_deg)} deg "
                   f"x speeds {list(base.speeds)} m/s, {base.num_frames} frames, errors from frame "
                   f"{ctx.metric_cfg.control_start_frame}, seed {base.seed}; w_facing = {d.facing_ratio:g} x w_move; "
                   f"w_move = 0 is the unguided model; guidance g = -(w_f dL_f + w_m dL_m) added to the "
                   f"posterior mean scaled by sigma_t (docs/control.md), velocities in m/frame.")
        table = weights_table(rows, speeds, caption, ctx.notes)
        out_dir = ctx.root / d.out_dir
        report = finite_or_none({"profile": ctx.profile, "runtime": ctx.runtime, "data": ctx.data, "checkpoints": ckpts,
                                 "settings": base.to_dict(), "facing_ratio": float(d.facing_ratio), "rows": rows})
        write_outputs(out_dir, run_, "diagnostics", tables=[table], documents={"cbg_weights.json": report},
                      log=[f"cbg_weights.{ext}" for ext in ("md", "csv", "json")])
    print(f"wrote {out_dir}/cbg_weights.md")
