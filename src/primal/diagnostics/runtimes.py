"""Diagnostic ``runtimes`` (diagnostics/dvc.yaml): the evaluation protocols on each runtime, side by side.

    python pipelines/runtimes.py profile=cpu      # -> reports/diagnostics/runtimes/

The protocols of ``diagnostics.runtimes.protocols`` (realism, impulses: their ``eval`` settings,
initial states, betas and seed) for every model of ``models``, once per runtime of ``runtimes``
(the first is the reference, torch): ASR, ANCR and ARD as the tables report them, and the fidelity
study's pelvis speed over seconds 6-8 and jitter of the same rollouts. Each other runtime is
compared with the reference per (model, protocol): the relative change of ASR and of the 6-8 s
speed against the tolerances below, which decide whether it may be a default anywhere
(docs/models.md#runtimes). The reference runtime also runs at the seeds of ``spread_seeds`` (other
initial states and noise draws): how far the measures move between seeds says what change the
protocol's rollouts can resolve at all. Writes ``runtimes.{md,csv,tex,json}`` at once.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from primal.diagnostics.context import make_context
from primal.diagnostics.measures import WINDOWS_S, fidelity_stats, window_key
from primal.diagnostics.outputs import write_outputs
from primal.eval.protocols import finite_or_none, load_models, run_protocol, select_initial_states
from primal.report.tables import Table, fmt, label
from primal.rollout.impulses import load_impulses
from primal.stages.common import tracked
from primal.stages.evaluation import settings_from_cfg

ASR_TOLERANCE = 0.10    # relative change of ASR a runtime may cause and still be a default
SPEED_TOLERANCE = 0.05  # relative change of the pelvis speed over seconds 6-8
SPEED = window_key(WINDOWS_S[-1])
MEASURES = ("asr", "ancr", "ard", SPEED, "jitter_pelvis", "jitter_feet")


def relative_change(value, reference) -> float | None:
    """(value - reference) / |reference|; None when either is missing or the reference is 0."""
    if value is None or reference is None or not math.isfinite(value) or not math.isfinite(reference) or reference == 0:
        return None
    return (value - reference) / abs(reference)


def verdict(row: dict) -> str:
    """Whether a runtime's row stays within the tolerances of its reference row."""
    changes = [(row.get("asr_change"), ASR_TOLERANCE), (row.get("speed_change"), SPEED_TOLERANCE)]
    known = [(c, tol) for c, tol in changes if c is not None]
    if not known:
        return "—"
    return "within" if all(abs(c) <= tol for c, tol in known) else "outside"


def run(cfg: DictConfig, root: Path) -> None:
    """Stage ``runtimes``: protocols x models x runtimes -> ``diagnostics.runtimes.out_dir``."""
    e, d = cfg.eval, cfg.diagnostics.runtimes
    runtimes = [str(r) for r in d.runtimes]
    if len(runtimes) < 2:
        raise ValueError(f"diagnostics.runtimes.runtimes: a reference and at least one more, got {runtimes}")
    ctx = make_context(cfg, root, pose_distance=True)

    def scores(joints):
        stats = fidelity_stats(joints, ctx.metric_cfg, windows=[WINDOWS_S[-1]])
        return {k: stats[k] for k in (SPEED, "jitter_pelvis", "jitter_feet")}

    rows = []
    with tracked(cfg, "runtimes", runtimes=",".join(runtimes)) as run_:
        models = {runtime: load_models([str(m) for m in d.models], root / e.model_dir, ctx.device, e.num_steps,
                                       OmegaConf.to_container(e.model_num_steps), e.spacing, e.ema,
                                       OmegaConf.to_container(e.rollout_overrides), skip_missing=False,
                                       runtime=runtime)[0] for runtime in runtimes}   # once, for every protocol
        for protocol in d.protocols:
            settings = settings_from_cfg(cfg, str(protocol))
            impulses = load_impulses(root / e.impulses.file) if protocol == "impulses" else None
            runs = [(r, r, r, settings) for r in runtimes] + [  # (row name, metric key, runtime, settings)
                (f"{runtimes[0]}, seed {seed}", f"{runtimes[0]}.seed{seed}", runtimes[0],
                 dataclasses.replace(settings, seed=int(seed))) for seed in d.spread_seeds]
            for row_name, key, runtime, run_settings in runs:
                states = select_initial_states(ctx.store("test"), run_settings.subsets, run_settings.chunk,
                                               run_settings.seed, run_settings.selection)
                m = run_protocol(models[runtime], states, run_settings, ctx.metric_cfg, ctx.pose_distance,
                                 impulses, scores=scores).metrics
                for name, s in m["models"].items():
                    row = {"model": name, "protocol": str(protocol), "runtime": row_name, "seed": run_settings.seed,
                           "checkpoint": ctx.relative(s["checkpoint"]), "num_sequences": s["num_sequences"],
                           "generate_s": s.get("generate_s"), **{k: s.get(k) for k in MEASURES}}
                    rows.append(row)
                    run_.log_metrics({f"{name}.{protocol}.{key}.{k}": v for k, v in row.items()
                                      if k in MEASURES and v is not None and math.isfinite(v)})
                    print(f"{name:14s} {protocol:9s} {row_name:9s} ASR {fmt(row['asr'], '.3f')}, speed 6-8 s "
                          f"{fmt(row[SPEED], '.3f')} m/s, {fmt(row['generate_s'], '.0f')} s", flush=True)
        for row in rows:
            ref = next(r for r in rows if (r["model"], r["protocol"], r["runtime"]) ==
                       (row["model"], row["protocol"], runtimes[0]))
            row["asr_change"] = relative_change(row["asr"], ref["asr"])
            row["speed_change"] = relative_change(row[SPEED], ref[SPEED])
            row["verdict"] = ("reference" if row is ref else "seed spread" if row["seed"] != ref["seed"]
                              else verdict(row))
        table = runtimes_table(rows, ctx, runtimes, float(e.ard.report_scale))
        report = finite_or_none({"profile": ctx.profile, "data": ctx.data, "runtimes": runtimes,
                                 "tolerances": {"asr": ASR_TOLERANCE, "speed_6_8s": SPEED_TOLERANCE},
                                 "num_steps": e.num_steps, "seed": ctx.seed,
                                 "spread_seeds": [int(x) for x in d.spread_seeds], "rows": rows})
        out_dir = ctx.root / d.out_dir
        write_outputs(out_dir, run_, "diagnostics", tables=[table], documents={"runtimes.json": report},
                      log=[f"runtimes.{ext}" for ext in ("md", "csv", "json")])
    print(f"wrote {out_dir}/runtimes.md")


def runtimes_table(rows: list[dict], ctx, runtimes: list[str], ard_scale: float) -> Table:
    cols = ["Model", "Protocol", "Runtime", "ASR ↓", "ANCR ↑", "ARD ×1e-3 ↓ (ours)", "Speed 6-8 s (m/s)",
            "Jitter pelvis (m/s²)", "Jitter feet (m/s²)", "ASR change", "Speed change", "Within tolerance",
            "Rollout s", "N"]
    body = [[label(r["model"]), r["protocol"], r["runtime"], r["asr"], r["ancr"],
             None if r["ard"] is None else r["ard"] * ard_scale, r[SPEED], r["jitter_pelvis"], r["jitter_feet"],
             r["asr_change"], r["speed_change"], r["verdict"], r["generate_s"], r["num_sequences"]] for r in rows]
    caption = (f"Profile: {ctx.profile}; data: {ctx.data}; the protocols' own initial states, betas and seed "
               f"({ctx.seed}), K={ctx.cfg.eval.num_steps}, EMA weights; checkpoints as named in runtimes.json. "
               f"Reference: {runtimes[0]}; changes are relative to its row of the same model and protocol. "
               f"Tolerance for a runtime to be offered as a default: ASR within {ASR_TOLERANCE:.0%} and the "
               f"pelvis speed over seconds 6-8 within {SPEED_TOLERANCE:.0%} (the impulse rollouts are shorter "
               f"than 8 s: ASR alone). Rows '{runtimes[0]}, seed N': the reference at another seed (other initial "
               f"states and noise draws) against its seed-{ctx.seed} row, the spread between seeds; a runtime's "
               f"change is paired (the same states and noise draws). Speed and jitter: the fidelity study's "
               f"measures of the same rollouts. "
               f"Rollout s: wall seconds of the protocol's rollouts on this machine.")
    return Table("runtimes", "The evaluation protocols on each runtime, side by side",
                 cols, body, ["", "", "", ".3f", ".3f", ".1f", ".3f", ".1f", ".1f", "+.1%", "+.1%", "", ".0f", "d"],
                 caption, ctx.notes)
