"""DVC stage `cbg_long`: classifier-based guidance over a long horizon, where turning can show.

    python pipelines/cbg_long.py profile=cpu

The CBG protocol of ``eval.cbg`` (same initial states, seed and goal construction) with the
horizon, directions and guidance modes of ``eval.cbg_long``: every model of ``eval.cbg_long.models``
rolls out each goal once per mode (``gradient``: docs/control.md, the release; ``projection``: x0 turned and
sheared towards the goal) and once unguided. Control errors are measured over the LAST
``eval.cbg_long.window_frames`` frames (the end of 8 s), with ASR, ANCR and ARD beside them: what
steering costs. Writes ``reports/studies/cbg_long/cbg_long.{md,csv,tex,json}`` at once.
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
from primal.eval.protocols import (build_pose_distance, finite_or_none, load_models, run_cbg,  # noqa: E402
                                   select_initial_states)
from primal.io_utils import atomic_path  # noqa: E402
from primal.report.tables import NOT_PAPER, Table, data_label, label  # noqa: E402


def _row(model: str, guidance: str, s: dict, speeds: list[str], directions: list[str]) -> list:
    return ([label(model), guidance] + [s.get("by_speed", {}).get(v, {}).get("velocity_error") for v in speeds]
            + [s.get("by_direction", {}).get(d, {}).get("facing_error_deg") for d in directions]
            + [s.get("asr"), s.get("ancr"), s.get("ard"), s.get("num_sequences")])


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    e, study = cfg.eval, cfg.eval.cbg_long
    torch.manual_seed(int(e.seed))
    frames, window = int(study.num_frames), int(study.window_frames)
    metrics = OmegaConf.to_container(e.metrics, resolve=True)
    metric_cfg = MetricConfig(**{**metrics, "control_start_frame": frames - window})
    base = replace(settings_from_cfg(cfg, "cbg"), num_frames=frames, directions_deg=list(study.directions_deg),
                   unguided_reference=False)
    store = ROOT / e.store_dir
    states = select_initial_states(MotionStore(store / "test"), base.subsets, base.chunk, base.seed, base.selection)
    a = e.ard
    pose_distance = build_pose_distance(MotionStore(store / "train"), a.kind, a.max_poses, int(e.seed),
                                        a.joint_reduce, a.candidates, a.nrdf_path, str(e.device))
    models, _ = load_models(list(study.models), ROOT / e.model_dir, str(e.device), e.num_steps,
                            spacing=e.spacing, ema=e.ema, skip_missing=False)
    speeds = [f"{s:g}" for s in base.speeds]
    directions = [f"{d:g}" for d in base.directions_deg]
    results, body = {}, []
    with tracked(cfg, "cbg_long") as run:
        for k, mode in enumerate(study.modes):
            settings = replace(base, guidance_mode=str(mode), unguided_reference=k == 0)
            m = run_cbg(models, states, settings, metric_cfg, pose_distance).metrics
            results[str(mode)] = m
            for name in m.get("diverged", {}):
                body.append([label(name), f"{mode}: diverged"] + [None] * (len(speeds) + len(directions) + 4))
            for name, s in m["models"].items():
                body.append(_row(name, str(mode), s, speeds, directions))
                run.log_metrics({f"{name}.{mode}.velocity_error": s["velocity_error"],
                                 f"{name}.{mode}.facing_error_deg": s["facing_error_deg"]})
                print(f"{name:14s} {mode:10s} velocity error {s['velocity_error']:.3f} m/s, facing "
                      f"{s['facing_error_deg']:.1f} deg, ASR {s['asr']:.3f}", flush=True)
            for name, s in m.get("unguided", {}).items():
                body.append(_row(name, "none", s, speeds, directions))
        data = data_label(ROOT / e.data_report)
        scale = float(a.report_scale)
        for r in body:
            r[-2] = None if r[-2] is None else r[-2] * scale
        cols = (["Model", "Guidance"] + [f"Vel. err. @{s} m/s ↓" for s in speeds]
                + [f"Facing err. @{d}° (deg) ↓" for d in directions] + ["ASR ↓", "ANCR ↑", "ARD ×1e-3 ↓ (ours)", "N"])
        fmts = ["", ""] + [".2f"] * len(speeds) + [".1f"] * len(directions) + [".3f", ".3f", ".1f", "d"]
        caption = (f"Profile: {cfg.profile_name}; data: {data}; checkpoints: "
                   + ", ".join(f"{label(m.name)}: {m.checkpoint.replace(str(ROOT) + '/', '')}" for m in models)
                   + f" (EMA: {bool(e.ema)}, K={e.num_steps}); {len(states)} initial states x directions "
                   f"{list(base.directions_deg)} deg (relative to each state's initial facing; 90 = its left) x "
                   f"speeds {list(base.speeds)} m/s, {frames} frames; control errors over the last {window} frames; "
                   f"gradient: docs/control.md with w_move {base.w_move:g}, w_facing {base.w_facing:g} (the release); "
                   f"projection: x0 turned by at most {base.max_turn_deg:g} deg and sheared by at most "
                   f"{base.max_dv:g} m/s per segment; 'none': the unguided model scored against the same goals "
                   f"(90 deg facing error means no turn). ARD: licence-free nearest-training-pose distance, not NRDF.")
        notes = [NOT_PAPER] if "amass" not in data.lower() or "not amass" in data.lower() else []
        table = Table("cbg_long", "Classifier-based guidance over 8 s: turning and speed at the end",
                      cols, body, fmts, caption, notes)
        out_dir = ROOT / study.out_dir
        with atomic_path(out_dir) as tmp:
            tmp.mkdir()
            table.write(tmp)
            (tmp / "cbg_long.json").write_text(json.dumps(finite_or_none(results), indent=2, sort_keys=True,
                                                          default=str) + "\n")
        for ext in ("md", "csv", "json"):
            run.log_artifact(out_dir / f"cbg_long.{ext}", "studies")
    print(f"wrote {out_dir}/cbg_long.md")


if __name__ == "__main__":
    main()
