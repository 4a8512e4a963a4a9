"""Tables (Markdown, CSV, LaTeX) from the evaluation metric files.

Inputs are the ``reports/eval/<protocol>/metrics.json`` files written by ``pipelines/evaluate.py``
(see :mod:`primal.eval.protocols`). Every table has

- one row per evaluated model, the paper's numbers for that model in the column right after ours
  (``PAPER_NUMBERS``, docs/evaluation.md, the one place they live), paper-only rows for the off-the-shelf
  baselines we do not run, and a ground-truth row (the same metrics on the test chunks, labelled real only for real data);
- a caption stating the profile, the data (from the data report), the checkpoints, the sampler
  steps and the initial-state counts, the ARD unit (ours is NOT the paper's NRDF unit), and, for
  anything but AMASS, a visible note that the numbers are not a reproduction of the paper.

The figures (per-frame traces, metric bars, ours next to the paper's) are in :mod:`primal.report.figures`;
:func:`render_tables` writes each table's bar figure with them.
"""
from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from primal.io_utils import write_text

# ----------------------------------------------------------------------------------------------
# the paper's numbers (docs/evaluation.md; paper Tab. 1, 2 and 3). ARD is x1e-3 in NRDF units; BPR in percent.
# ----------------------------------------------------------------------------------------------

PAPER_NUMBERS: dict[str, dict[str, dict[str, Any]]] = {
    "realism": {  # Tab. 1
        "incontext_15f": {"label": "InContext (ours)", "asr": 0.024, "ancr": 1.0, "ard": 0.074, "bpr": None},
        "adaln_15f": {"label": "AdaLN (ours)", "asr": 0.036, "ancr": 1.0, "ard": 0.147, "bpr": None},
        "dart": {"label": "DART (our implemented)", "asr": 0.072, "ancr": 1.0, "ard": 0.077, "bpr": 34.88},
        "dip": {"label": "DiP (our implemented)", "asr": 0.065, "ancr": 1.0, "ard": 0.174, "bpr": 41.15},
    },
    "realism_off_the_shelf": {  # Tab. 1, baselines we do not run
        "dip_off_the_shelf": {"label": "DiP (off-the-shelf)", "asr": 0.067, "ancr": 1.0, "ard": 7.373, "bpr": 20.81},
        "closd": {"label": "CLoSD (off-the-shelf)", "asr": 0.019, "ancr": 1.0, "ard": 1.994, "bpr": 9.17},
        "motionlcm": {"label": "MotionLCM (off-the-shelf)", "asr": 0.149, "ancr": 1.0, "ard": None, "bpr": None},
    },
    "impulses": {  # Tab. 2
        "incontext_15f": {"label": "InContext", "asr": 0.088, "ancr": 1.0, "ard": 0.511, "bpr": None},
        "dart": {"label": "DART diffusion", "asr": 0.159, "ancr": 0.961, "ard": 2.259, "bpr": 21.29},
        "dip": {"label": "DiP", "asr": 0.126, "ancr": 0.995, "ard": 0.645, "bpr": 10.50},
        "incontext_8f": {"label": "InContext-8f", "asr": 0.172, "ancr": 0.995, "ard": 7.903, "bpr": 30.66},
    },
    "cbg": {},  # the paper reports CBG only in its supplementary material (not available)
    "action": {  # Tab. 3 (ASR / ARD / R-precision)
        "controlnet": {"label": "Ours (ControlNet)", "asr": 0.215, "ard": 0.064, "r_precision": 0.96},
        "omnicontrolnet": {"label": "OmniControlNet", "asr": 0.299, "ard": 0.063, "r_precision": 0.90},
        "finetune": {"label": "Finetuning", "asr": 0.253, "ard": 0.060, "r_precision": 0.87},
    },
    "target": {},  # the paper shows target reaching qualitatively; no numbers to compare with
}

MODEL_LABELS = {"incontext_15f": "InContext", "adaln_15f": "AdaLN", "incontext_8f": "InContext-8f",
                "dip": "DiP-style", "dart": "DART-style", "controlnet": "ControlNet (ours)",
                "omnicontrolnet": "OmniControlNet", "finetune": "Finetuning", "base": "Base model (no adaptor)"}
GT_LABEL = "Ground truth"


def gt_label(data: str | None) -> str:
    """The ground-truth row's name: "real" only when the data are (the embedded default is synthetic)."""
    synthetic = data is None or "synthetic" in data.lower() or "not amass" in data.lower()
    return f"{GT_LABEL} ({'synthetic' if synthetic else 'real'} test chunks)"


# PRIMAL's models, which the paper samples with K = 50 (the baselines use their own chains)
PAPER_STEPS_50 = ("incontext_15f", "adaln_15f", "incontext_8f")
TABLE_NAMES = {"realism": "table1_realism", "impulses": "table2_impulses", "cbg": "cbg_control"}
TITLES = {"realism": "Motion realism (Tab. 1)", "impulses": "Reactions to induced impulses (Tab. 2)",
          "cbg": "Classifier-based guidance: speed and direction control"}
NOT_PAPER = ("NOT a reproduction of the paper: these numbers come from the embedded synthetic data "
             "(procedural motions, not AMASS) and measure the code path, not the method.")


def data_label(path: str | Path) -> str:
    """The data the store was prepared from: the data report's ``data`` key."""
    import json

    try:
        return str(json.loads(Path(path).read_text()).get("data", "unknown (no `data` key in the data report)"))
    except (OSError, ValueError):
        return f"unknown (no data report at {path})"


def fmt(value, spec: str) -> str:
    """A number for a log line: ``format(value, spec)``, or a dash for a missing one."""
    return "—" if value is None else format(value, spec)


def label(name: str) -> str:
    return MODEL_LABELS.get(name, name)


def ordered(m: Mapping[str, Any], key: str = "models") -> dict[str, Any]:
    """``m[key]`` in evaluation order (``m["order"]``; JSON files store keys sorted)."""
    rows = dict(m.get(key, {}))
    order = [k for k in m.get("order", []) if k in rows]
    return {k: rows[k] for k in order + [k for k in rows if k not in order]}


# ----------------------------------------------------------------------------------------------
# a table
# ----------------------------------------------------------------------------------------------

def _md_row(cells) -> str:
    """One markdown table row; a '|' inside a cell is escaped so it does not split the column."""
    return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"


@dataclass
class Table:
    """Columns, rows of cells (str / float / int / None) with per-column number formats, a caption."""

    name: str
    title: str
    columns: list[str]
    rows: list[list[Any]]
    formats: list[str]
    caption: str
    notes: list[str] = field(default_factory=list)

    def cell(self, value: Any, j: int) -> str:
        if value is None or (isinstance(value, float) and not np.isfinite(value)):
            return "—"
        if isinstance(value, (int, float)) and not isinstance(value, bool) and self.formats[j]:
            return format(value, self.formats[j])
        return str(value)

    def text_rows(self) -> list[list[str]]:
        return [[self.cell(v, j) for j, v in enumerate(r)] for r in self.rows]

    # --- renderers -------------------------------------------------------------------------------
    def to_markdown(self) -> str:
        out = [f"# {self.title}", ""]
        out += [f"> **{n}**" if n == NOT_PAPER else f"> {n}" for n in self.notes]
        if self.notes:
            out.append("")
        out.append(_md_row(self.columns))
        out.append("|" + "|".join("---" if j == 0 else "---:" for j in range(len(self.columns))) + "|")
        out += [_md_row(r) for r in self.text_rows()]
        out += ["", f"*{self.caption}*", ""]
        return "\n".join(out)

    def to_csv(self) -> str:
        """Comment lines (``# ``) with the title, notes and caption, then the table (raw numbers)."""
        buf = io.StringIO()
        for line in [self.title, *self.notes, self.caption]:
            buf.write("# " + line.replace("\n", " ") + "\n")
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow(["" if v is None or (isinstance(v, float) and not np.isfinite(v)) else v for v in r])
        return buf.getvalue()

    def to_latex(self) -> str:
        esc = _latex_escape
        spec = "l" + "r" * (len(self.columns) - 1)
        lines = ["\\begin{table}[t]", "\\centering", "\\small", f"\\begin{{tabular}}{{{spec}}}", "\\toprule",
                 " & ".join(esc(c) for c in self.columns) + " \\\\", "\\midrule"]
        for r in self.text_rows():
            if r[0].startswith(GT_LABEL):
                lines.append("\\midrule")
            lines.append(" & ".join(esc(c).replace("—", "--") for c in r) + " \\\\")
        lines += ["\\bottomrule", "\\end{tabular}"]
        cap = " ".join([f"\\textbf{{{esc(n)}}}" if n == NOT_PAPER else esc(n) for n in self.notes] + [esc(self.caption)])
        lines += [f"\\caption{{{esc(self.title)}. {cap}}}", f"\\label{{tab:{self.name}}}", "\\end{table}", ""]
        return "\n".join(lines)

    def write(self, out_dir: str | Path) -> dict[str, Path]:
        out_dir = Path(out_dir)
        paths = {ext: out_dir / f"{self.name}.{ext}" for ext in ("md", "csv", "tex")}
        write_text(paths["md"], self.to_markdown())
        write_text(paths["csv"], self.to_csv())
        write_text(paths["tex"], self.to_latex())
        return paths


_LATEX = {"\\": "\\textbackslash{}", "&": "\\&", "%": "\\%", "$": "\\$", "#": "\\#", "_": "\\_",
          "{": "\\{", "}": "\\}", "~": "\\textasciitilde{}", "^": "\\textasciicircum{}",
          "↓": "$\\downarrow$", "↑": "$\\uparrow$", "×": "$\\times$", "≥": "$\\geq$", "°": "$^\\circ$"}


def _latex_escape(s: str) -> str:
    return "".join(_LATEX.get(ch, ch) for ch in str(s))


# ----------------------------------------------------------------------------------------------
# captions
# ----------------------------------------------------------------------------------------------

def counts_text(m: Mapping[str, Any]) -> str:
    init = m.get("initial_states", {})
    parts = []
    for sub, c in init.get("subsets", {}).items():
        s = f"{sub} {c['selected']}"
        if c["selected"] < c["requested"]:
            s += f" of {c['requested']} asked (only {c['available']} chunks exist)"
        parts.append(s)
    return (f"{init.get('total', '?')} initial states ({', '.join(parts)}; non-overlapping "
            f"{init.get('chunk_frames', '?')}-frame chunks of the test split)")


# the training settings a caption compares with the paper's: dotted keys of a run's resolved config
SETTING_KEYS: dict[str, str] = {
    "train.max_steps": "training steps", "train.batch_size": "batch", "train.lr": "lr",
    "train.lr_schedule": "lr schedule", "train.ema_decay": "EMA",
    "train.normalize": "standardised states", "train.loss.standardised_fk_scale": "FK-term scale on standardised states",
    "train.self_seed.prob": "self-seeded share",
    "model.d_model": "width", "model.depth": "layers", "model.heads": "heads", "model.ff": "FF width",
    "model.history": "history frames", "model.future": "future frames",
    "body.kind": "body model", "body.num_betas": "betas"}


def _get(cfg: Mapping[str, Any], dotted: str) -> Any:
    for k in dotted.split("."):
        if not isinstance(cfg, Mapping) or k not in cfg:
            return None
        cfg = cfg[k]
    return cfg


def setting_deviations(ours: Mapping[str, Any], paper: Mapping[str, Any],
                       keys: Mapping[str, str] = SETTING_KEYS) -> list[str]:
    """'<label> <ours> (paper <theirs>)' for every key of ``keys`` whose value differs between two
    resolved run configs (keys absent from either are skipped: an older run's config may predate one)."""
    out = []
    for key, name in keys.items():
        a, b = _get(ours, key), _get(paper, key)
        if a != b and a is not None and b is not None:
            out.append(f"{name} {a:g} (paper {b:g})" if isinstance(a, float) and isinstance(b, float)
                       else f"{name} {a} (paper {b})")
    if "body.kind" in keys and _get(ours, "body.kind") == "mannequin":
        out.append("betas drawn as 16 N(0, 1) values, of which the mannequin uses the first 10")
    return out


def deviations_text(per_model: Mapping[str, Sequence[str]]) -> str:
    """One caption part: the departures every model shares, then each model's own."""
    if not per_model:
        return "departures from the paper's training setting: not recorded"
    shared = [d for d in next(iter(per_model.values())) if all(d in v for v in per_model.values())]
    own = [f"{label(k)}: " + ", ".join(d for d in v if d not in shared) for k, v in per_model.items()
           if any(d not in shared for d in v)]
    return ("departures from the paper's training setting: " + (", ".join(shared) or "none shared")
            + ("; " + "; ".join(own) if own else ""))


def caption(protocol: str, m: Mapping[str, Any], data: str | None = None, profile: str | None = None,
            deviations: Mapping[str, Sequence[str]] | None = None, extra: Sequence[str] = ()) -> str:
    """Profile, data, checkpoints, sampler steps, counts, lengths, seed, ARD unit, and (given the
    per-model lists of :func:`setting_deviations`) every departure from the paper's setting;
    ``extra``: further parts (the study's BPR)."""
    models = ordered(m)
    steps = ", ".join(f"{label(k)} {v.get('num_steps')}" for k, v in models.items())
    ckpts = ", ".join(f"{label(k)}: {v.get('checkpoint')}" for k, v in models.items())
    ard = (m.get("ard_model") or {}).get("unit_note", "not computed")
    parts = [f"Profile: {profile or m.get('profile', '?')}", f"runtime: {m.get('runtime', 'torch')}",
             f"data: {data or m.get('data', '?')}",
             f"sampler: DDPM, denoising steps per segment {steps or 'n/a'} ({m.get('spacing', '?')} spacing, "
             f"EMA weights: {m.get('ema', '?')})", f"checkpoints: {ckpts or 'none'}", counts_text(m),
             f"{m.get('num_frames', '?')} generated frames per sequence at 30 fps, betas ~ N(0, I), seed {m.get('seed', '?')}"]
    if protocol == "impulses":
        parts.append(f"impulses: {', '.join(m.get('impulses', []))} (each applied to every initial state)")
    if protocol == "cbg":
        c, st = m.get("conditions", {}), m.get("settings", {})
        from primal.rollout.settings import GUIDANCE  # the one guidance default (torch-free)

        mode = st.get("guidance_mode", GUIDANCE.mode)
        parts.append(f"guidance: {mode} (" + (f"x0 turned by at most {st.get('max_turn_deg')} deg and sheared by at most "
                     f"{st.get('max_dv')} m/s per segment, docs/control.md#projection-mode" if mode == "projection" else
                     f"w_move {st.get('w_move')}, w_facing {st.get('w_facing')}, the release, docs/control.md#gradient-mode")
                     + ")")
        parts.append(f"goals: directions {c.get('directions_deg')} deg relative to the initial facing x speeds "
                     f"{c.get('speeds')} m/s; errors from frame {c.get('start_frame')}; the paper reports CBG only "
                     f"in its supplementary material, so there are no paper numbers")
    if deviations is not None:
        parts.append(deviations_text(deviations))
    paper_k = [label(k) for k, v in models.items() if v.get("num_steps") not in (None, 50) and k in PAPER_STEPS_50]
    if paper_k:
        parts.append(f"sampler steps below the paper's 50 for {', '.join(paper_k)}")
    parts.append(f"ARD (ours) printed x1e3, unit {ard}; the paper's ARD column is NRDF x1e-3 (not comparable)")
    parts.append("ASR/ANCR thresholds: " + thresholds_text(m.get("metric_config", {})))
    bad = {label(k): v["non_finite"] for k, v in ordered(m).items() if v.get("non_finite")}
    bad.update({f"{label(k)} unguided": v["non_finite"] for k, v in m.get("unguided", {}).items() if v.get("non_finite")})
    parts.append("sequences with a NaN/inf metric (left out of that metric's mean): "
                 + (", ".join(f"{k} {n}" for k, n in bad.items()) if bad else "none"))
    if m.get("skipped"):
        parts.append("not evaluated (no checkpoint): " + ", ".join(label(k) for k in m["skipped"]))
    if m.get("unsupported"):
        parts.append("no classifier-based guidance in: " + ", ".join(label(k) for k in m["unsupported"]))
    if m.get("diverged"):
        parts.append("guided rollouts that ran away and were stopped (no metrics): "
                     + "; ".join(f"{label(k)}: {v}" for k, v in m["diverged"].items()))
    gt_frames = (m.get("ground_truth") or {}).get("num_frames", m.get("num_frames", "?"))
    parts.append(f"paper numbers: docs/evaluation.md (paper Tab. 1/2); ground truth: the same metrics on the first {gt_frames} "
                 f"frames of the same test chunks (their own betas; real only when the data are)")
    parts += list(extra)
    return "; ".join(parts) + "."


def thresholds_text(c: Mapping[str, Any]) -> str:
    if not c:
        return "?"
    return (f"feet {c.get('foot_joints')} |h| < {c.get('contact_height')} m and speed > {c.get('skate_speed')} m/s; "
            f"collision below {c.get('penetration_height')} m")


def notes(m: Mapping[str, Any], data: str | None, profile: str | None) -> list[str]:
    out = []
    d = str(data or m.get("data", ""))
    if "amass" not in d.lower() or "not amass" in d.lower():
        out.append(NOT_PAPER)
    p = profile or m.get("profile")
    if p != "paper":
        out.append(f"Profile `{p}`: smaller models, fewer initial states and fewer sampler steps than the paper "
                   "(profile=paper runs docs/evaluation.md exactly).")
    out.append("ARD here is a nearest-training-pose distance, not the paper's NRDF unit: compare ARD only "
               "within a column.")
    return out


# ----------------------------------------------------------------------------------------------
# the three tables
# ----------------------------------------------------------------------------------------------

def ard_cell(v: Any, scale: float) -> Any:
    return None if v is None else float(v) * scale


def bpr_caption(study: Mapping[str, Any] | None, reason: str | None = None) -> str:
    """The caption part of the BPR (ours) column: counts and 95 % Wilson intervals, or why it is empty."""
    what = "BPR (ours): share of the blind side-by-side answers that prefer the baseline over InContext (docs/study.md)"
    if not study or not study.get("answers"):
        why = (study or {}).get("reason") or reason or "no study scored"
        return f"{what}: — ({why}; put the study page's answer files in study/answers and run `dvc repro study_score tables`)"
    cis = []
    for name, b in study.get("baselines", {}).items():
        lo, hi = b.get("ci95") or (None, None)
        if b.get("bpr") is not None:
            cis.append(f"{label(name)} [{100 * lo:.1f}, {100 * hi:.1f}] % ({b['prefer_baseline']}/{b['answers']})")
    return (f"{what}: {study.get('participants')} participants, {study.get('answers')} answers; 95 % Wilson "
            f"intervals: {', '.join(cis) or 'none'}")


def realism_table(protocol: str, m: Mapping[str, Any], data: str | None = None, profile: str | None = None,
                  ard_scale: float = 1000.0, deviations: Mapping[str, Sequence[str]] | None = None,
                  study: Mapping[str, Any] | None = None, study_reason: str | None = None) -> Table:
    """Tab. 1 (protocol='realism') or Tab. 2 (protocol='impulses'); ``study``: this protocol's entry of
    ``reports/study/bpr.json`` (:func:`primal.study.scoring.score_answers`), ``study_reason``: why there is none."""
    from primal.study.scoring import bpr_percent

    paper = PAPER_NUMBERS.get(protocol, {})
    cols = ["Model", "ASR ↓", "ASR (paper)", "ANCR ↑", "ANCR (paper)", "ARD ×1e-3 ↓ (ours)",
            "ARD ×1e-3 (paper, NRDF)", "BPR % (ours)", "BPR % (paper)", "ASR (GMD var.) ↓", "N"]
    fmts = ["", ".3f", ".3f", ".3f", ".3f", ".3f", ".3f", ".2f", ".2f", ".3f", "d"]
    rows = []
    for name, s in ordered(m).items():
        p = paper.get(name, {})
        rows.append([label(name), s.get("asr"), p.get("asr"), s.get("ancr"), p.get("ancr"),
                     ard_cell(s.get("ard"), ard_scale), p.get("ard"), bpr_percent(study, name), p.get("bpr"),
                     s.get("asr_gmd"), s.get("num_sequences")])
    for name in m.get("skipped", {}):
        p = paper.get(name, {})
        if p:
            rows.append([f"{label(name)} (not evaluated)", None, p.get("asr"), None, p.get("ancr"), None,
                         p.get("ard"), None, p.get("bpr"), None, None])
    if protocol == "realism":
        for p in PAPER_NUMBERS["realism_off_the_shelf"].values():
            rows.append([f"{p['label']} (paper only)", None, p["asr"], None, p["ancr"], None, p["ard"], None, p["bpr"],
                         None, None])
    g = m.get("ground_truth", {})
    rows.append([gt_label(data), g.get("asr"), None, g.get("ancr"), None, ard_cell(g.get("ard"), ard_scale), None, None,
                 None, g.get("asr_gmd"), g.get("num_sequences")])
    return Table(TABLE_NAMES[protocol], TITLES[protocol], cols, rows, fmts,
                 caption(protocol, m, data, profile, deviations, [bpr_caption(study, study_reason)]),
                 notes(m, data, profile))


def cbg_table(m: Mapping[str, Any], data: str | None = None, profile: str | None = None,
              ard_scale: float = 1000.0, deviations: Mapping[str, Sequence[str]] | None = None) -> Table:
    """CBG control: velocity error per goal speed and overall, facing error, realism; guided and
    unguided rows per model, then the ground truth (no goal: control errors undefined)."""
    speeds = [f"{s:g}" for s in m.get("conditions", {}).get("speeds", [])]
    cols = (["Model", "Guidance"] + [f"Vel. err. @{s} m/s ↓" for s in speeds] +
            ["Vel. err. (all) ↓", "Facing err. (deg) ↓", "ASR ↓", "ANCR ↑", "ARD ×1e-3 ↓ (ours)", "Paper", "N"])
    fmts = ["", ""] + [".3f"] * len(speeds) + [".3f", ".1f", ".3f", ".3f", ".3f", "", "d"]

    def row(name: str, guidance: str, s: Mapping[str, Any]) -> list[Any]:
        by = s.get("by_speed", {})
        return ([name, guidance] + [by.get(sp, {}).get("velocity_error") for sp in speeds] +
                [s.get("velocity_error"), s.get("facing_error_deg"), s.get("asr"), s.get("ancr"),
                 ard_cell(s.get("ard"), ard_scale), "n/a (Sup. Mat.)", s.get("num_sequences")])

    rows = []
    for name, s in ordered(m).items():
        rows.append(row(label(name), "CBG", s))
        if name in m.get("unguided", {}):
            rows.append(row(label(name), "none", m["unguided"][name]))
    for kind, what in (("unsupported", "not supported"), ("diverged", "CBG: diverged")):
        for name in m.get(kind, {}):
            rows.append([label(name), what] + [None] * (len(cols) - 4) + ["n/a (Sup. Mat.)", None])
            if name in m.get("unguided", {}) and name not in m.get("models", {}):
                rows.append(row(label(name), "none", m["unguided"][name]))
    g = m.get("ground_truth", {})
    gt = row(gt_label(data), "—", g)
    gt[-2] = None
    rows.append(gt)
    return Table(TABLE_NAMES["cbg"], TITLES["cbg"], cols, rows, fmts, caption("cbg", m, data, profile, deviations),
                 notes(m, data, profile))


def build_table(protocol: str, m: Mapping[str, Any], data: str | None = None, profile: str | None = None,
                ard_scale: float = 1000.0, deviations: Mapping[str, Sequence[str]] | None = None,
                study: Mapping[str, Any] | None = None, study_reason: str | None = None) -> Table:
    if protocol in ("realism", "impulses"):
        return realism_table(protocol, m, data, profile, ard_scale, deviations, study, study_reason)
    if protocol == "cbg":
        return cbg_table(m, data, profile, ard_scale, deviations)
    raise ValueError(f"unknown protocol {protocol!r}")


def render_tables(metrics: Mapping[str, Mapping[str, Any]], out_dir: str | Path, data: str | None = None,
                  profile: str | None = None, ard_scale: float = 1000.0,
                  deviations: Mapping[str, Sequence[str]] | None = None, bpr: Mapping[str, Any] | None = None,
                  bpr_reason: str | None = None) -> dict[str, dict[str, Path]]:
    """Write ``<out_dir>/<table>.{md,csv,tex}`` for every protocol in ``metrics`` and the bar figures
    ``<out_dir>/figures/<table>_bars.png``; returns {protocol: {ext: path}}. ``deviations``: per
    model, its departures from the paper's training setting (:func:`setting_deviations`). ``bpr``:
    the study's scores per protocol (``reports/study/bpr.json``), or None with ``bpr_reason``."""
    from primal.report.figures import plot_paper_bars  # not at the top: figures imports this module

    out = {}
    for protocol, m in metrics.items():
        names = set(ordered(m)) | set(m.get("diverged", {})) | set(m.get("unguided", {}))
        t = build_table(protocol, m, data, profile, ard_scale,
                        None if deviations is None else {k: v for k, v in deviations.items() if k in names},
                        (bpr or {}).get(protocol), bpr_reason if bpr is None else f"no {protocol} study set was scored")
        out[protocol] = t.write(out_dir)
        png = Path(out_dir) / "figures" / f"{t.name}_bars.png"
        plot_paper_bars(protocol, m, png, f"{t.title} — {profile or m.get('profile')} profile, {data or m.get('data')}")
        out[protocol]["png"] = png
    return out
