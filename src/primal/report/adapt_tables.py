"""The adaptation tables: Tab. 3 (actions) and target reaching, from ``reports/eval/{action,target}/metrics.json``.

Rows: each adaptor (ControlNet, the OmniControlNet and finetuning baselines), the unadapted base
model, then the ground truth (action: the labelled test chunks scored against their own labels;
target: real motion has no target). Captions state the profile, the data, the base and adaptor
checkpoints, the sampler, the counts, the CFG scale, the classifier, and every departure of the
adaptation and base training from the paper's setting.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from primal.report.tables import (PAPER_NUMBERS, Table, ard_cell, counts_text, deviations_text, gt_label,
                                  label, notes, ordered, thresholds_text)

ADAPT_TABLE_NAMES = {"action": "table3_action", "target": "target_reaching"}
ADAPT_TITLES = {"action": "Few-shot action adaptation (Tab. 3)", "target": "Target reaching with adaptors"}
# the adaptation settings a caption compares with the paper's (dotted keys of an adaptor's config.yaml)
ADAPT_SETTING_KEYS = {"adapt.lr": "lr", "adapt.batch_size": "batch", "adapt.max_steps": "steps",
                      "adapt.ema_decay": "EMA"}


def adapt_caption(m: Mapping[str, Any], data: str | None, profile: str | None,
                  deviations: Mapping[str, Sequence[str]] | None, extra: Sequence[str] = ()) -> str:
    models = ordered(m)
    ckpts = ", ".join(f"{label(k)}: {v.get('checkpoint')}" for k, v in models.items())
    steps = {v.get("num_steps") for v in models.values()}
    ard = (m.get("ard_model") or {}).get("unit_note", "not computed")
    parts = [f"Profile: {profile or m.get('profile', '?')}", f"data: {data or m.get('data', '?')}",
             f"base model: {m.get('base_checkpoint', '?')} (frozen; the adaptors' sha256-checked base)",
             f"checkpoints: {ckpts or 'none'}",
             f"sampler: DDPM, {', '.join(map(str, sorted(steps, key=str)))} denoising steps per segment "
             f"({m.get('spacing', '?')} spacing, EMA weights), classifier-free guidance scale {m.get('gamma', '?')}",
             counts_text(m).replace("of the test split", "of the test split" if m.get("protocol") == "target"
                                    else "of the labelled test clips"),
             f"{m.get('num_frames', '?')} generated frames per sequence at 30 fps, betas ~ N(0, I), "
             f"seed {m.get('seed', '?')}"]
    parts += list(extra)
    if deviations is not None:
        parts.append(deviations_text(deviations))
    parts.append(f"ARD (ours) printed x1e3, unit {ard}; the paper's ARD column is NRDF x1e-3 (not comparable)")
    parts.append("ASR/ANCR thresholds: " + thresholds_text(m.get("metric_config", {})))
    bad = {label(k): v["non_finite"] for k, v in models.items() if v.get("non_finite")}
    parts.append("sequences with a NaN/inf metric (left out of that metric's mean): "
                 + (", ".join(f"{k} {n}" for k, n in bad.items()) if bad else "none"))
    if m.get("skipped"):
        parts.append("not evaluated (no adaptor): " + ", ".join(label(k) for k in m["skipped"]))
    return "; ".join(parts) + "."


def action_table(m: Mapping[str, Any], data: str | None = None, profile: str | None = None, ard_scale: float = 1000.0,
                 deviations: Mapping[str, Sequence[str]] | None = None) -> Table:
    """Tab. 3: ASR, ARD and R-precision per method (ours next to the paper's), R-precision per action."""
    paper = PAPER_NUMBERS["action"]
    labels = list(m.get("labels", []))
    cols = (["Method", "ASR ↓", "ASR (paper)", "ARD ×1e-3 ↓ (ours)", "ARD ×1e-3 (paper, NRDF)", "R-prec. ↑",
             "R-prec. (paper)"] + [f"R-prec. {a}" for a in labels] + ["ANCR ↑", "N"])
    fmts = ["", ".3f", ".3f", ".3f", ".3f", ".3f", ".2f"] + [".2f"] * len(labels) + [".3f", "d"]

    def row(name: str, s: Mapping[str, Any], p: Mapping[str, Any]) -> list[Any]:
        by = s.get("by_action", {})
        return ([name, s.get("asr"), p.get("asr"), ard_cell(s.get("ard"), ard_scale), p.get("ard"),
                 s.get("r_precision"), p.get("r_precision")] + [by.get(a, {}).get("r_precision") for a in labels]
                + [s.get("ancr"), s.get("num_sequences")])

    rows = [row(label(k), s, paper.get(k, {})) for k, s in ordered(m).items()]
    rows += [[f"{label(k)} (not evaluated)"] + [None] * 5 + [paper.get(k, {}).get("r_precision")]
             + [None] * (len(labels) + 2) for k in m.get("skipped", {})]
    rows.append(row(gt_label(data), m.get("ground_truth", {}), {}))
    clf = m.get("classifier") or {}
    acc = (clf.get("metrics") or {}).get("top1")
    extra = [f"actions asked: {', '.join(labels)} (each from every initial state)",
             f"R-precision: top-1 of the action classifier {clf.get('path', '?')} (test accuracy "
             f"{'?' if acc is None else f'{acc:.2f}'} on the labelled test chunks) on each generated sequence, "
             "against the asked action; ground truth: the test chunks against their own labels",
             "paper numbers: docs/evaluation.md (paper Tab. 3, on the authors' ~3 min of personal mocap)"]
    return Table(ADAPT_TABLE_NAMES["action"], ADAPT_TITLES["action"], cols, rows, fmts,
                 adapt_caption(m, data, profile, deviations, extra), notes(m, data, profile))


def target_table(m: Mapping[str, Any], data: str | None = None, profile: str | None = None, ard_scale: float = 1000.0,
                 deviations: Mapping[str, Sequence[str]] | None = None) -> Table:
    """Target reaching: target error and success share per distance and overall, realism."""
    c = m.get("conditions", {})
    dists = [f"{d:g}" for d in c.get("distances", [])]
    cols = (["Method"] + [f"Target err. @{d} m ↓" for d in dists] + ["Target err. (all) ↓"]
            + [f"Reached @{d} m ↑" for d in dists] + ["Reached (all) ↑", "Final dist. (m) ↓", "ASR ↓",
                                                    "ARD ×1e-3 ↓ (ours)", "N"])
    fmts = [""] + [".3f"] * (len(dists) + 1) + [".2f"] * (len(dists) + 1) + [".3f", ".3f", ".3f", "d"]

    def row(name: str, s: Mapping[str, Any]) -> list[Any]:
        by = s.get("by_distance", {})
        return ([name] + [by.get(d, {}).get("target_error") for d in dists] + [s.get("target_error")]
                + [by.get(d, {}).get("reached") for d in dists] + [s.get("reached"), s.get("final_distance"),
                                                                  s.get("asr"), ard_cell(s.get("ard"), ard_scale),
                                                                  s.get("num_sequences")])

    rows = [row(label(k), s) for k, s in ordered(m).items()]
    rows += [[f"{label(k)} (not evaluated)"] + [None] * (len(cols) - 1) for k in m.get("skipped", {})]
    rows.append(row(gt_label(data), m.get("ground_truth", {})))
    extra = [f"targets: {c.get('distances')} m along directions {c.get('directions_deg')} deg relative to the initial "
             f"facing (90 = the body's left), fixed in the world and re-expressed in each segment's frame",
             f"target error: the closest the pelvis comes to the target (m, horizontal); reached: within "
             f"{c.get('success_radius')} m; ground truth: real motion has no target (errors not defined)",
             "the paper shows target reaching without numbers to compare with"]
    return Table(ADAPT_TABLE_NAMES["target"], ADAPT_TITLES["target"], cols, rows, fmts,
                 adapt_caption(m, data, profile, deviations, extra), notes(m, data, profile))


ADAPT_TABLES = {"action": action_table, "target": target_table}

