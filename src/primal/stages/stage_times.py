"""DVC stage ``stage_times`` (the DAG's last): each stage's wall time, read back from MLflow.

Every tracked stage opens one MLflow run (:func:`primal.stages.common.tracked`, tag ``primal.stage``;
``primal generate`` tags ``generate``). This stage takes, for each DVC stage, the most recent
FINISHED run of the config's profile in ``cfg.experiment`` of ``cfg.tracking.uri`` and writes
``reports/stage_times.md`` and ``reports/stage_times.json``: one row per stage (start in UTC, wall
seconds = end - start), sorted by start, the wall span from the first start to the last end, the
sum of the stage times, the machine's CPUs and torch threads, and the DVC stages with no run.

How a run names its DVC stage (:func:`dvc_stage`): ``a`` -> ``a``, ``a/b`` -> ``a@b``, ``a/b/c``
-> ``a@b-c`` (a matrix item); ``evaluate/<protocol>`` is the gathered report of a protocol
(``gather@`` or ``evaluate_adapt@``); ``generate`` runs by their ``out`` parameter
(``reports/generate/impulse.npz`` -> ``generate@impulse``); ``gamma_sweep`` spans its multirun's
parent and jobs and its ``gamma_sweep/report`` run (:func:`gamma_sweep_span`).
"""
from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from urllib.parse import urlparse

from omegaconf import DictConfig

from primal.io_utils import write_json, write_text

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
os.environ.setdefault("DVC_NO_ANALYTICS", "1")

OUT_MD, OUT_JSON = "reports/stage_times.md", "reports/stage_times.json"
SELF = "stage_times"  # this stage: not tracked, not a row
ALIASES = {"evaluate": ("gather", "evaluate_adapt")}  # evaluate/<protocol>: a protocol's gathered report
SWEEP = "gamma_sweep"  # its runs: the multirun's parent, one job per gamma, then gamma_sweep/report


@dataclass
class Run:
    """What this report needs of one MLflow run (times in ms since the epoch, end None while running)."""

    run_id: str
    stage: str  # the primal.stage tag ("" for a sweep's parent run)
    start: int
    end: int | None
    status: str
    profile: str | None = None
    parent: str | None = None
    params: dict = field(default_factory=dict)
    resumed: bool = False  # a training continued from its saved checkpoint (tag ``resumed_from``), not from scratch


SESSION_GAP_S = 600  # an idle stretch this long between stages: they ran in separate `dvc repro` invocations


def utc(ms: int | None) -> str | None:
    return None if ms is None else datetime.fromtimestamp(ms / 1000, tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def sqlite_path(uri: str, root: Path) -> Path | None:
    """The file of a ``sqlite:///`` URI (relative paths from ``root``, where DVC runs the stages)."""
    if not uri.startswith("sqlite:///"):
        return None
    p = Path(uri[len("sqlite:///"):])
    return p if p.is_absolute() else Path(root) / p


def store_uri(uri: str, root: Path) -> tuple[str, str | None]:
    """(URI to open, why there is nothing to read or None). A missing local store is never created."""
    db = sqlite_path(uri, root)
    if db is not None:
        return (f"sqlite:///{db}", None) if db.is_file() else (uri, f"no MLflow store at {db}")
    parsed = urlparse(uri)
    if parsed.scheme in ("", "file"):
        p = Path(parsed.path if parsed.scheme else uri)
        p = p if p.is_absolute() else Path(root) / p
        return (str(p), None) if p.is_dir() else (uri, f"no MLflow store at {p}")
    return uri, None


def read_runs(uri: str, experiment: str) -> list[Run] | None:
    """Every active run of ``experiment`` (None when the experiment does not exist)."""
    from mlflow.entities import ViewType
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        return None
    runs, token = [], None
    while True:
        page = client.search_runs([exp.experiment_id], run_view_type=ViewType.ACTIVE_ONLY, max_results=1000,
                                  order_by=["attributes.start_time DESC"], page_token=token)
        for r in page:
            t = r.data.tags
            if "primal.stage" not in t and t.get("primal.kind") != "sweep":
                continue
            runs.append(Run(r.info.run_id, t.get("primal.stage", ""), int(r.info.start_time),
                            None if r.info.end_time is None else int(r.info.end_time), r.info.status,
                            t.get("primal.profile"), t.get("mlflow.parentRunId"), dict(r.data.params),
                            resumed=bool(t.get("resumed_from"))))
        token = page.token
        if not token:
            return runs


def dvc_stage(run: Run, stages: Sequence[str] | None) -> str | None:
    """The DVC stage address a run times (None: a run outside the DAG, e.g. ``real_seeds``)."""
    name, *rest = run.stage.split("/")
    if name == SWEEP:
        return SWEEP if stages is None or SWEEP in stages else None
    if name == "generate" and not rest and run.params.get("out"):
        rest = [Path(run.params["out"]).stem]
    item = "-".join(rest)
    candidates = [f"{n}@{item}" if item else n for n in (name, *ALIASES.get(name, ()))]
    if stages is None:
        return candidates[0]
    return next((c for c in candidates if c in stages), None)


def gamma_sweep_span(report: Run, runs: Iterable[Run]) -> int:
    """The start of the gamma sweep ``report`` closes: its multirun's parent run, or else the
    earliest of that multirun's jobs (the latest jobs started before the report)."""
    runs = list(runs)
    jobs = [r for r in runs if r.stage.startswith(f"{SWEEP}/gamma_") and r.start <= report.start]
    if not jobs:
        return report.start
    last = max(jobs, key=lambda r: r.start)
    group = [r for r in jobs if r.parent == last.parent] if last.parent else [last]
    parents = [r.start for r in runs if last.parent and r.run_id == last.parent]
    return min([r.start for r in group] + parents)


def stage_rows(runs: Sequence[Run], profile: str, stages: Sequence[str] | None) -> tuple[list[dict], list[str]]:
    """(one row per DVC stage: its most recent FINISHED run, sorted by start; the tracked stage
    names outside the DAG). Runs of another profile are left out (untagged ones, ``generate``, kept).
    A resumed training (:attr:`Run.resumed`: ``dvc repro`` re-ran it after a change that left its run's identity
    as it was, and it continued from its checkpoints, often with no step left) does not time what a fresh
    repro spends on it: the row is its last run from scratch, marked ``resumed_later``."""
    latest: dict[str, Run] = {}
    resumed: dict[str, Run] = {}
    outside: set[str] = set()
    for r in runs:
        if not r.stage or r.status != "FINISHED" or r.end is None or r.profile not in (None, profile):
            continue
        if r.stage.startswith(f"{SWEEP}/") and r.stage != f"{SWEEP}/report":
            continue  # a job of the sweep: counted in gamma_sweep's span
        name = dvc_stage(r, stages)
        book = resumed if r.resumed else latest
        if name is None:
            outside.add(r.stage)
        elif name not in book or r.start > book[name].start:
            book[name] = r
    rows = []
    for name, r in {**resumed, **latest}.items():  # a resumed run only where none started from scratch
        start = gamma_sweep_span(r, runs) if name == SWEEP else r.start
        rows.append({"stage": name, "mlflow_stage": r.stage, "run_id": r.run_id, "start_utc": utc(start),
                     "end_utc": utc(r.end), "wall_s": round((r.end - start) / 1000, 1), "status": r.status,
                     "resumed_later": not r.resumed and name in resumed and resumed[name].start > r.start,
                     "_start": start, "_end": r.end})
    rows.sort(key=lambda row: row["_start"])
    return rows, sorted(outside)


def dvc_stages(root: Path) -> tuple[list[str] | None, list[str]]:
    """The default DAG's stage addresses (``pretrain@dip``, ``evaluate@cbg-dart``, ...: ./dvc.yaml's, what
    ``dvc repro`` runs; diagnostics/dvc.yaml's runs count as outside it) and its frozen stages (their
    outputs are in git: ``dvc repro`` never runs them); (None, []) without a DVC repo."""
    try:
        from dvc.repo import Repo

        with Repo(str(root)) as repo:
            main = (root / "dvc.yaml").resolve()
            stages = [s for s in repo.index.stages if Path(s.dvcfile.path).resolve() == main]
            return [s.name for s in stages if not s.frozen], [s.name for s in stages if s.frozen]
    except Exception:
        return None, []


def torch_threads() -> int | None:
    try:
        import torch

        return torch.get_num_threads()
    except Exception:
        return None


def machine(cfg: DictConfig) -> dict:
    return {"profile": str(cfg.profile_name), "cpu_count": os.cpu_count(), "torch_threads": torch_threads()}


def report(cfg: DictConfig, root: Path, stages: Sequence[str] | None, frozen: Sequence[str] = ()) -> dict:
    """The report as one JSON-able dict (``note`` set when there is nothing to read). ``frozen``: the
    DAG's frozen stages, listed apart (never timed: ``dvc repro`` restores their outputs from git)."""
    out = {**machine(cfg), "experiment": str(cfg.experiment), "tracking_uri": str(cfg.tracking.uri),
           "stages": [], "not_tracked": [], "outside_dag": [], "frozen": list(frozen), "note": None}
    if not cfg.tracking.enabled:
        return {**out, "note": "tracking is disabled (tracking.enabled=false): no stage times"}
    uri, why = store_uri(str(cfg.tracking.uri), Path(root))
    if why:
        return {**out, "note": f"{why}: no stage times"}
    runs = read_runs(uri, str(cfg.experiment))
    if runs is None:
        return {**out, "note": f"no MLflow experiment {cfg.experiment!r} in {uri}: no stage times"}
    rows, outside = stage_rows(runs, str(cfg.profile_name), stages)
    timed = {r["stage"] for r in rows}
    out.update(outside_dag=outside, dvc_stages_known=stages is not None,
               not_tracked=[s for s in (stages or []) if s not in timed and s != SELF])
    if rows:
        first, last = min(r["_start"] for r in rows), max(r["_end"] for r in rows)
        out["total"] = {"first_start_utc": utc(first), "last_end_utc": utc(last),
                        "span_s": round((last - first) / 1000, 1),
                        "sum_s": round(sum(r["wall_s"] for r in rows), 1), "num_stages": len(rows),
                        "largest_gap_s": round(largest_gap(rows) / 1000, 1)}
    out["stages"] = [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]
    return out


def largest_gap(rows: Sequence[dict]) -> int:
    """The longest idle stretch (ms) between one stage's end and the next start, in start order."""
    spans = sorted((r["_start"], r["_end"]) for r in rows)
    gaps, reach = [0], spans[0][1]
    for start, end in spans[1:]:
        gaps.append(start - reach)
        reach = max(reach, end)
    return max(gaps)


def minutes(s: float) -> str:
    return f"{s:.1f} s ({s / 60:.1f} min)"


def markdown(rep: dict) -> str:
    if rep["note"]:
        return f"Stage times ({rep['profile']} profile): {rep['note']}.\n"
    lines = [f"# Stage wall times ({rep['profile']} profile)", "",
             f"Machine: {rep['cpu_count']} CPUs (`os.cpu_count()`), {rep['torch_threads']} torch threads. "
             f"MLflow: `{rep['tracking_uri']}`, experiment `{rep['experiment']}`; each stage's most recent "
             f"FINISHED run of this profile (a stage `dvc repro` did not re-run keeps its older run).", "",
             "| Stage | MLflow stage | Start (UTC) | Wall (s) | Status |", "|---|---|---|---:|---|"]
    lines += [f"| {r['stage']} | {r['mlflow_stage']} | {r['start_utc']} | {r['wall_s']:.1f} | {r['status']} |"
              for r in rep["stages"]]
    t = rep.get("total")
    lines.append("")
    if t:
        lines.append(f"Total wall span, first start ({t['first_start_utc']}) to last end ({t['last_end_utc']}): "
                     f"{minutes(t['span_s'])}; sum of the {t['num_stages']} stage times: {minutes(t['sum_s'])}.")
        if t.get("largest_gap_s", 0) > SESSION_GAP_S:
            lines.append("")
            lines.append(f"The runs come from more than one `dvc repro` (up to {minutes(t['largest_gap_s'])} between "
                         "one stage's end and the next start): the span is not the time of one repro; the sum is "
                         "closer to it, with each stage timed on the machine and load of its own run (see the starts).")
    else:
        lines.append("No FINISHED stage run of this profile.")
    if not rep.get("dvc_stages_known"):
        lines.append("")
        lines.append("The DVC stage list could not be read: untracked stages unknown.")
    elif rep["not_tracked"]:
        lines.append("")
        lines.append("Not tracked (no FINISHED MLflow run of this profile, not timed): "
                     + ", ".join(f"`{s}`" for s in rep["not_tracked"]) + ".")
    resumed = [r["stage"] for r in rep["stages"] if r.get("resumed_later")]
    if resumed:
        lines.append("")
        lines.append("Resumed by a later `dvc repro` (it continued their saved training, with little or nothing left "
                     "to train), so timed by their last run from scratch: " + ", ".join(f"`{s}`" for s in resumed) + ".")
    if rep.get("frozen"):
        lines.append("")
        lines.append("Frozen (outputs in git, restored by `dvc repro`, never run by it, not timed): "
                     + ", ".join(f"`{s}`" for s in rep["frozen"]) + ".")
    if rep["outside_dag"]:
        lines.append("")
        lines.append("Tracked runs outside the DAG (not in the table): "
                     + ", ".join(f"`{s}`" for s in rep["outside_dag"]) + ".")
    return "\n".join(lines) + "\n"


def run(cfg: DictConfig, root: Path) -> dict:
    """Stage ``stage_times``: ``reports/stage_times.{md,json}`` under ``root`` (its dvc.yaml: the DAG)."""
    root = Path(root)
    rep = report(cfg, root, *dvc_stages(root))
    write_json(root / OUT_JSON, rep)
    write_text(root / OUT_MD, markdown(rep))
    print((root / OUT_MD).read_text(), end="")
    return rep
