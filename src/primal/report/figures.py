"""Figures (PNG) from the evaluation metric files: per-frame traces (foot height, pelvis speed),
metric bars (ours / ground truth), ours next to the paper's numbers, and the CFG-scale sweep.

The tables, their labels and the paper's numbers live in :mod:`primal.report.tables`.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from primal.io_utils import atomic_path
from primal.motion.layout import FPS
from primal.report.tables import PAPER_NUMBERS, label, ordered


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    _plt().close(fig)


def plot_traces(curves: Mapping[str, Mapping[str, np.ndarray]], key: str, path: str | Path, title: str = "",
                fps: float = FPS, ylabel: str = "", reference: float | None = None,
                goals: Sequence[float] | None = None, panels: Mapping[str, str] | None = None) -> None:
    """Per-frame curves ``curves[row][key]`` over time, one line per row (ground truth dashed black).
    With ``panels`` ({part: title}), one panel per part of ``<key>@<part>`` curves; with ``goals`` (CBG),
    one panel per goal speed (``speed@<s>`` curves) with the goal as a line."""
    plt = _plt()
    goal_of = {f"{g:g}": g for g in goals or ()}
    panels = {f"{g:g}": f"goal speed {g:g} m/s" for g in goals} if goals else dict(panels or {None: ""})
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 3.4), squeeze=False)
    for ax, (part, panel_title) in zip(axes[0], panels.items()):
        k = key if part is None else f"{key}@{part}"
        goal = goal_of.get(part)
        for row, cs in curves.items():
            v = cs.get(k, cs.get(key) if row == "ground_truth" and goals else None)  # CBG: one unguided truth
            if v is None:
                continue
            t = np.arange(len(v)) / fps
            style = {"color": "k", "ls": "--"} if row == "ground_truth" else {}
            ax.plot(t, v, label=label(row) if row != "ground_truth" else "ground truth", lw=1.3, **style)
        if reference is not None:
            ax.axhline(reference, color="grey", lw=0.8, ls=":", label=f"{reference:g} m")
        if goal is not None:
            ax.axhline(goal, color="red", lw=0.8, ls=":", label=f"goal {goal:g} m/s")
        if panel_title:
            ax.set_title(panel_title, fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    _save(fig, path)


PROTOCOL_METRICS = {"cbg": ["velocity_error", "facing_error_deg"], "action": ["r_precision"],
                    "target": ["target_error", "reached"]}


def plot_metric_bars(m: Mapping[str, Any], path: str | Path, title: str = "") -> None:
    """Bars of ASR, ANCR, ARD (and the protocol's own: CBG errors, R-precision, target errors) per
    model, with the ground truth."""
    plt = _plt()
    rows = {label(k): v for k, v in ordered(m).items()}
    rows.update({f"{label(k)} (no CBG)": v for k, v in ordered(m, "unguided").items()})
    rows["ground truth"] = m.get("ground_truth", {})
    keys = ["asr", "ancr", "ard"] + PROTOCOL_METRICS.get(m.get("protocol"), [])
    fig, axes = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 3.4), squeeze=False)
    names = list(rows)
    for ax, k in zip(axes[0], keys):
        vals = [rows[n].get(k) for n in names]
        vals = [np.nan if v is None else v for v in vals]
        colors = ["k" if n == "ground truth" else f"C{i}" for i, n in enumerate(names)]
        ax.bar(range(len(names)), vals, color=colors)
        ax.set_xticks(range(len(names)))
        ax.set_xticklabels(names, rotation=45, ha="right", fontsize=7)
        ax.set_title(k, fontsize=9)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    _save(fig, path)


def plot_paper_bars(protocol: str, m: Mapping[str, Any], path: str | Path, title: str = "") -> None:
    """ASR and ANCR of ours next to the paper's, per model, with the ground truth (CBG: velocity
    error per goal speed, guided vs unguided)."""
    plt = _plt()
    if protocol == "cbg":
        speeds = [f"{s:g}" for s in m.get("conditions", {}).get("speeds", [])]
        names = list(ordered(m))
        fig, ax = plt.subplots(figsize=(max(4.0, 1.6 * len(names) * max(len(speeds), 1)), 3.4))
        w = 0.8 / max(2 * len(speeds), 1)
        for i, sp in enumerate(speeds):
            for j, (src, tag) in enumerate(((m.get("models", {}), "CBG"), (m.get("unguided", {}), "none"))):
                vals = [src.get(n, {}).get("by_speed", {}).get(sp, {}).get("velocity_error") for n in names]
                vals = [np.nan if v is None else v for v in vals]
                ax.bar(np.arange(len(names)) + (2 * i + j) * w, vals, w, label=f"{sp} m/s, guidance {tag}")
        ax.set_xticks(np.arange(len(names)) + w * (len(speeds) - 0.5))
        ax.set_xticklabels([label(n) for n in names], fontsize=8)
        ax.set_ylabel("velocity error (m/s)")
        ax.legend(fontsize=7)
    else:
        paper = PAPER_NUMBERS.get(protocol, {})
        names = list(ordered(m)) + ["ground_truth"]
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
        for ax, k in zip(axes, ("asr", "ancr")):
            ours = [(m["ground_truth"] if n == "ground_truth" else m["models"][n]).get(k) for n in names]
            pap = [paper.get(n, {}).get(k) for n in names]
            x = np.arange(len(names))
            ax.bar(x - 0.2, [np.nan if v is None else v for v in ours], 0.4, label="ours")
            ax.bar(x + 0.2, [np.nan if v is None else v for v in pap], 0.4, label="paper")
            ax.set_xticks(x)
            ax.set_xticklabels(["ground truth" if n == "ground_truth" else label(n) for n in names],
                               rotation=30, ha="right", fontsize=8)
            ax.set_title(k.upper(), fontsize=9)
            ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    _save(fig, path)


def plot_gamma_sweep(rows: Sequence[Mapping[str, Any]], path: str | Path, title: str = "") -> None:
    """R-precision and ASR against the CFG scale gamma, one line per method (stage gamma_sweep)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    for ax, key, name in zip(axes, ("r_precision", "asr"), ("R-precision ↑", "ASR ↓")):
        for method in dict.fromkeys(r["method"] for r in rows):
            pts = sorted((r["gamma"], r[key]) for r in rows if r["method"] == method and r[key] is not None)
            ax.plot([g for g, _ in pts], [v for _, v in pts], "o-", label=label(method))
        ax.set_xlabel("CFG scale γ")
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    _save(fig, path)
