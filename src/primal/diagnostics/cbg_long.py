"""Diagnostic ``cbg_long`` (DVC stage): classifier-based guidance over a long horizon, where turning can show.

    python pipelines/cbg_long.py profile=cpu

The CBG protocol of ``eval.cbg`` (same initial states, seed and goal construction) with the horizon,
directions and guidance modes of ``diagnostics.cbg_long``: every model of its ``models`` rolls out
each goal once per mode (``gradient``: docs/control.md, the release; ``projection``: x0 turned and
sheared towards the goal) and once unguided. Control errors are measured over the LAST
``window_frames`` frames (the end of 8 s), with ASR, ANCR and ARD beside them: what steering costs.
Writes ``reports/diagnostics/cbg_long/cbg_long.{md,csv,tex,json}`` at once.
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


def _row(model: str, guidance: str, s: dict, speeds: list[str], directions: list[str]) -> list:
    return ([label(model), guidance] + [s.get("by_speed", {}).get(v, {}).get("velocity_error") for v in speeds]
            + [s.get("by_direction", {}).get(d, {}).get("facing_error_deg") for d in directions]
            + [s.get("asr"), s.get("ancr"), s.get("ard"), s.get("num_sequences")])


def run(cfg: DictConfig, root: Path) -> None:
    """Stage ``cbg_long``: models x guidance modes over ``diagnostics.cbg_long.num_frames`` -> its ``out_dir``."""
    e, d = cfg.eval, cfg.diagnostics.cbg_long
    frames, window = int(d.num_frames), int(d.window_frames)
    base = replace(settings_from_cfg(cfg, "cbg"), num_frames=frames, directions_deg=list(d.directions_deg),
                   unguided_reference=False)
    ctx = make_context(cfg, root, base.subsets, base.chunk, metrics={"control_start_frame": frames - window},
                       pose_distance=True, models=d.models, num_steps=e.num_steps)
    models = ctx.models
    speeds = [f"{s:g}" for s in base.speeds]
    directions = [f"{x:g}" for x in base.directions_deg]
    results, body = {}, []
    with tracked(cfg, "cbg_long") as run_:
        for k, mode in enumerate(d.modes):
            settings = replace(base, guidance_mode=str(mode), unguided_reference=k == 0)
            m = run_cbg(models, ctx.states, settings, ctx.metric_cfg, ctx.pose_distance).metrics
            for s in [*m["models"].values(), *m.get("unguided", {}).values()]:  # portable: no machine paths
                s["checkpoint"] = ctx.relative(s["checkpoint"])
            results[str(mode)] = m
            for name in m.get("diverged", {}):
                body.append([label(name), f"{mode}: diverged"] + [None] * (len(speeds) + len(directions) + 4))
            for name, s in m["models"].items():
                body.append(_row(name, str(mode), s, speeds, directions))
                run_.log_metrics({f"{name}.{mode}.velocity_error": s["velocity_error"],
                                  f"{name}.{mode}.facing_error_deg": s["facing_error_deg"]})
                print(f"{name:14s} {mode:10s} velocity error {s['velocity_error']:.3f} m/s, facing "
                      f"{s['facing_error_deg']:.1f} deg, ASR {s['asr']:.3f}", flush=True)
            for name, s in m.get("unguided", {}).items():
                body.append(_row(name, "none", s, speeds, directions))
        scale = float(e.ard.report_scale)
        for r in body:
            r[-2] = None if r[-2] is None else r[-2] * scale
        cols = (["Model", "Guidance"] + [f"Vel. err. @{s} m/s ↓" for s in speeds]
                + [f"Facing err. @{x}° (deg) ↓" for x in directions] + ["ASR ↓", "ANCR ↑", "ARD ×1e-3 ↓ (ours)", "N"])
        fmts = ["", ""] + [".2f"] * len(speeds) + [".1f"] * len(directions) + [".3f", ".3f", ".1f", "d"]
        caption = (f"Profile: {ctx.setting}; data: {ctx.data}; checkpoints: "
                   + ", ".join(f"{label(m.name)}: {ctx.relative(m.checkpoint)}" for m in models)
                   + f" (EMA: {bool(e.ema)}, K={e.num_steps}); {len(ctx.states)} initial states x directions "
                   f"{list(base.directions_deg)} deg (relative to each state's initial facing; 90 = its left) x "
                   f"speeds {list(base.speeds)} m/s, {frames} frames; control errors over the last {window} frames; "
                   f"gradient: docs/control.md with w_move {base.w_move:g}, w_facing {base.w_facing:g} (the release); "
                   f"projection: x0 turned by at most {base.max_turn_deg:g} deg and sheared by at most "
                   f"{base.max_dv:g} m/s per segment; 'none': the unguided model scored against the same goals "
                   f"(90 deg facing error means no turn). ARD: licence-free nearest-training-pose distance, not NRDF.")
        table = Table("cbg_long", "Classifier-based guidance over 8 s: turning and speed at the end",
                      cols, body, fmts, caption, ctx.notes)
        out_dir = ctx.root / d.out_dir
        write_outputs(out_dir, run_, "diagnostics", tables=[table], documents={"cbg_long.json": finite_or_none(results)},
                      log=[f"cbg_long.{ext}" for ext in ("md", "csv", "json")])
    print(f"wrote {out_dir}/cbg_long.md")
