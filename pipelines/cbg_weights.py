"""DVC stage `cbg_weights`: how CBG's control errors depend on the guidance weight and on K.

    python pipelines/cbg_weights.py profile=cpu
    python pipelines/cbg_weights.py profile=cpu 'eval.cbg_weights.w_move=[0,50]' 'eval.cbg_weights.num_steps=[10]'

For every model of ``eval.cbg_weights.models``, every K of ``num_steps`` and every movement weight
of ``w_move`` (the facing weight is ``facing_ratio`` x w_move, the release's 25 / 50), the CBG
protocol of ``eval.cbg`` (same initial states, goals, seed and metrics as stage evaluate@cbg) is
rolled out; w_move = 0 is the unguided reference. A setting whose rollout runs away is kept as a
row marked "diverged" (the rollout's error is in the JSON). Writes
``reports/studies/cbg_weights/cbg_weights.{md,csv,tex,json}`` at once and logs them to MLflow.
The release weights (50 / 25) assume a model that listens to the noisy input x_t: a weight that
helps one checkpoint can blow up another, so rerun this study for every checkpoint you guide.
"""
from __future__ import annotations

import json
from dataclasses import replace

import hydra
from omegaconf import DictConfig, OmegaConf

from common import ROOT, tracked

import torch  # noqa: E402

from evaluate import settings_from_cfg  # noqa: E402
from primal.data.store import MotionStore  # noqa: E402
from primal.eval.metrics import MetricConfig  # noqa: E402
from primal.eval.protocols import finite_or_none, load_models, run_cbg, select_initial_states  # noqa: E402
from primal.io_utils import atomic_path  # noqa: E402
from primal.report.tables import NOT_PAPER, Table, data_label, label  # noqa: E402


def study_table(rows: list[dict], speeds: list[str], caption: str, notes: list[str]) -> Table:
    cols = (["Model", "K", "w_move", "w_facing"] + [f"Vel. err. @{s} m/s ↓" for s in speeds] +
            ["Vel. err. (all) ↓", "Facing err. (deg) ↓", "ASR ↓", "ANCR ↑", "N", "Rollout"])
    fmts = ["", "d", "g", "g"] + [".3f"] * len(speeds) + [".3f", ".1f", ".3f", ".3f", "d", ""]
    body = [[label(r["model"]), r["num_steps"], r["w_move"], r["w_facing"]] +
            [r["by_speed"].get(s) for s in speeds] +
            [r["velocity_error"], r["facing_error_deg"], r["asr"], r["ancr"], r["num_sequences"],
             "diverged (stopped)" if r["diverged"] else "ok"] for r in rows]
    return Table("cbg_weights", "Classifier-based guidance: control error vs weight and denoising steps",
                 cols, body, fmts, caption, notes)


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    e, study = cfg.eval, cfg.eval.cbg_weights
    torch.manual_seed(int(e.seed))
    metric_cfg = MetricConfig(**OmegaConf.to_container(e.metrics, resolve=True))
    base = replace(settings_from_cfg(cfg, "cbg"), unguided_reference=False, guidance_mode="gradient")  # its weights
    states = select_initial_states(MotionStore(ROOT / e.store_dir / "test"), base.subsets, base.chunk, base.seed,
                                   base.selection)
    rows, ckpts = [], {}
    with tracked(cfg, "cbg_weights") as run:
        for k in study.num_steps:
            models, skipped = load_models(list(study.models), ROOT / e.model_dir, str(e.device), int(k),
                                          spacing=e.spacing, ema=e.ema, skip_missing=False)
            for w in study.w_move:
                settings = replace(base, w_move=float(w), w_facing=float(w) * float(study.facing_ratio))
                result = run_cbg(models, states, settings, metric_cfg)
                for m in models:
                    ckpts[m.name] = str(m.checkpoint).replace(str(ROOT) + "/", "")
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
                    run.log_metrics({f"{m.name}.K{k}.w{w:g}.velocity_error": row["velocity_error"],
                                     f"{m.name}.K{k}.w{w:g}.facing_error_deg": row["facing_error_deg"]})
        data = data_label(ROOT / e.data_report)
        speeds = [f"{s:g}" for s in base.speeds]
        caption = (f"Profile: {cfg.profile_name}; data: {data}; checkpoints: "
                   + ", ".join(f"{label(n)}: {p}" for n, p in ckpts.items())
                   + f" (EMA: {bool(e.ema)}); {len(states)} initial states x directions {list(base.directions_deg)} deg "
                   f"x speeds {list(base.speeds)} m/s, {base.num_frames} frames, errors from frame "
                   f"{metric_cfg.control_start_frame}, seed {base.seed}; w_facing = {study.facing_ratio:g} x w_move; "
                   f"w_move = 0 is the unguided model; guidance g = -(w_f dL_f + w_m dL_m) added to the "
                   f"posterior mean scaled by sigma_t (docs/control.md), velocities in m/frame.")
        notes = [NOT_PAPER] if "amass" not in data.lower() or "not amass" in data.lower() else []
        table = study_table(rows, speeds, caption, notes)
        out_dir = ROOT / study.out_dir
        report = finite_or_none({"profile": cfg.profile_name, "data": data, "checkpoints": ckpts,
                                 "settings": base.to_dict(), "facing_ratio": float(study.facing_ratio), "rows": rows})
        with atomic_path(out_dir) as tmp:
            tmp.mkdir()
            table.write(tmp)
            (tmp / "cbg_weights.json").write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
        for ext in ("md", "csv", "json"):
            run.log_artifact(out_dir / f"cbg_weights.{ext}", "studies")
    print(f"wrote {out_dir}/cbg_weights.md")


if __name__ == "__main__":
    main()
