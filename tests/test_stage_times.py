"""The ``stage_times`` stage (primal.stages.stage_times): per-stage wall times read back from a
temporary sqlite MLflow store with runs of known start and end times."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from fakes import compose_config

from primal.stages import stage_times

T0 = 1_700_000_000_000  # ms since the epoch: 2023-11-14T22:13:20Z
DAG = ["synthesize", "prepare", "pretrain@dip", "evaluate@dip", "gather@realism", "generate@impulse",
       "generate@goal", "gamma_sweep", "study_score", "tables", "stage_times"]
FROZEN = ["pretrain@long"]  # trained once, in git: `dvc repro` never runs it


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> str:
    """One sqlite store for the module (each test its own experiment: the store's setup takes seconds)."""
    return f"sqlite:///{tmp_path_factory.mktemp('mlflow') / 'mlflow.db'}"


def add_run(client, exp_id: str, stage: str | None, start_s: float, end_s: float | None, status: str = "FINISHED",
            profile: str | None = "cpu", parent: str | None = None, params: dict | None = None, **tags) -> str:
    if stage is not None:
        tags["primal.stage"] = stage
    if profile is not None and stage is not None:
        tags["primal.profile"] = profile
    if parent:
        tags["mlflow.parentRunId"] = parent
    run_id = client.create_run(exp_id, start_time=T0 + int(start_s * 1000), tags=tags,
                               run_name=f"primal/{stage}").info.run_id
    for k, v in (params or {}).items():
        client.log_param(run_id, k, v)
    if end_s is not None:
        client.set_terminated(run_id, status=status, end_time=T0 + int(end_s * 1000))
    return run_id


def cfg_for(uri: str, experiment: str, *overrides: str):
    return compose_config(f"tracking.uri={uri}", f"experiment={experiment}", "profile=cpu", *overrides)


def test_one_row_per_stage_from_its_latest_finished_run_the_totals_and_the_untracked_stages(
        store, tmp_path, monkeypatch):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=store)
    exp = client.create_experiment("times")
    add_run(client, exp, "prepare", -100, -50)                    # an older run of prepare: not the latest
    add_run(client, exp, "synthesize", 0, 10)
    add_run(client, exp, "prepare", 10, 30)
    add_run(client, exp, "pretrain/dip", 30, 90)
    add_run(client, exp, "pretrain/dip", 140, 150, status="FAILED")  # newer but failed: ignored
    add_run(client, exp, "evaluate/dip", 90, 93)                  # a model's parts: evaluate@dip
    add_run(client, exp, "evaluate/realism", 93, 94)              # a protocol's report: gather@realism
    add_run(client, exp, "generate", 94, 99, profile=None, params={"out": "reports/generate/impulse.npz"})
    parent = add_run(client, exp, None, 100, 128, **{"primal.kind": "sweep"})
    add_run(client, exp, "gamma_sweep/gamma_0", 101, 110, parent=parent)
    add_run(client, exp, "gamma_sweep/gamma_1", 111, 127, parent=parent)
    add_run(client, exp, "gamma_sweep/report", 129, 130)
    add_run(client, exp, "tables", 131, 133, profile="smoke")     # another profile: not this report's
    add_run(client, exp, "real_seeds", 200, 300)                  # tracked, not a DVC stage
    add_run(client, exp, "synthesize", 400, None)                 # still running: ignored
    monkeypatch.setattr(stage_times, "dvc_stages", lambda root: (DAG, FROZEN))

    rep = stage_times.run(cfg_for(store, "times"), tmp_path)

    rows = [(r["stage"], r["mlflow_stage"], r["wall_s"], r["status"]) for r in rep["stages"]]
    assert rows == [("synthesize", "synthesize", 10.0, "FINISHED"), ("prepare", "prepare", 20.0, "FINISHED"),
                    ("pretrain@dip", "pretrain/dip", 60.0, "FINISHED"),
                    ("evaluate@dip", "evaluate/dip", 3.0, "FINISHED"),
                    ("gather@realism", "evaluate/realism", 1.0, "FINISHED"),
                    ("generate@impulse", "generate", 5.0, "FINISHED"),
                    ("gamma_sweep", "gamma_sweep/report", 30.0, "FINISHED")]  # sweep parent's start -> report's end
    assert rep["stages"][0]["start_utc"] == "2023-11-14T22:13:20Z"
    assert rep["stages"][-1]["start_utc"] == "2023-11-14T22:15:00Z"
    assert rep["total"] == {"first_start_utc": "2023-11-14T22:13:20Z", "last_end_utc": "2023-11-14T22:15:30Z",
                            "span_s": 130.0, "sum_s": 129.0, "num_stages": 7, "largest_gap_s": 1.0}
    assert rep["not_tracked"] == ["generate@goal", "study_score", "tables"]  # this stage itself left out
    assert rep["outside_dag"] == ["real_seeds"]
    assert rep["frozen"] == FROZEN
    assert rep["profile"] == "cpu" and rep["cpu_count"] >= 1 and rep["torch_threads"] >= 1

    assert json.loads((tmp_path / "reports/stage_times.json").read_text()) == rep
    md = (tmp_path / "reports/stage_times.md").read_text()
    assert "| pretrain@dip | pretrain/dip | 2023-11-14T22:13:50Z | 60.0 | FINISHED |" in md
    assert "130.0 s (2.2 min)" in md and "129.0 s (2.1 min)" in md
    assert "Not tracked" in md and "`study_score`" in md and "`real_seeds`" in md
    assert "more than one `dvc repro`" not in md
    assert "Frozen (outputs in git, restored by `dvc repro`, never run by it, not timed): `pretrain@long`." in md


def test_runs_of_separate_repros_are_said_to_be():
    """A stage re-run a day later: the span is not one repro's time, and the report says so."""
    ms = lambda s: T0 + int(s * 1000)  # noqa: E731
    rows = [{"_start": ms(0), "_end": ms(10)}, {"_start": ms(5), "_end": ms(40)}, {"_start": ms(41), "_end": ms(50)}]
    assert stage_times.largest_gap(rows) == 1000  # overlaps count as no gap
    rows.append({"_start": ms(86_450), "_end": ms(86_460)})
    assert stage_times.largest_gap(rows) == 86_400_000
    rep = {"profile": "cpu", "note": None, "cpu_count": 2, "torch_threads": 2, "tracking_uri": "u", "experiment": "e",
           "stages": [], "not_tracked": [], "outside_dag": [], "dvc_stages_known": True,
           "total": {"first_start_utc": "a", "last_end_utc": "b", "span_s": 86460.0, "sum_s": 70.0, "num_stages": 4,
                     "largest_gap_s": 86400.0}}
    assert "more than one `dvc repro` (up to 86400.0 s (1440.0 min)" in stage_times.markdown(rep)


def test_a_resumed_training_is_timed_by_its_last_run_from_scratch(store, tmp_path, monkeypatch):
    """``dvc repro`` after a change that leaves a training's identity as it was continues it from its
    checkpoints (a second, or the steps after its last one): the stage's time is its last run from scratch,
    and the report says so."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=store)
    exp = client.create_experiment("resumed")
    add_run(client, exp, "pretrain/dip", 30, 90, resumed_from="")                               # from scratch
    add_run(client, exp, "pretrain/dip", 200, 201, resumed_from="checkpoints/dip/last.ckpt")    # the later repro
    add_run(client, exp, "prepare", 199, 200)
    add_run(client, exp, "evaluate/dip", 300, 310, resumed_from="checkpoints/x/last.ckpt")      # all there is of it
    monkeypatch.setattr(stage_times, "dvc_stages", lambda root: (DAG, FROZEN))

    rep = stage_times.run(cfg_for(store, "resumed"), tmp_path)

    rows = {r["stage"]: (r["wall_s"], r["resumed_later"]) for r in rep["stages"]}
    assert rows == {"pretrain@dip": (60.0, True), "prepare": (1.0, False), "evaluate@dip": (10.0, False)}
    md = (tmp_path / "reports/stage_times.md").read_text()
    assert "Resumed by a later `dvc repro`" in md and "timed by their last run from scratch: `pretrain@dip`." in md


def test_a_gamma_sweep_without_its_parent_run_starts_at_its_first_job():
    jobs = [stage_times.Run("a", "gamma_sweep/gamma_0", 5, 9, "FINISHED", parent="p0"),   # an older sweep
            stage_times.Run("b", "gamma_sweep/gamma_0", 20, 30, "FINISHED", parent="p1"),
            stage_times.Run("c", "gamma_sweep/gamma_1", 25, 35, "FINISHED", parent="p1")]
    report = stage_times.Run("r", "gamma_sweep/report", 40, 41, "FINISHED")
    assert stage_times.gamma_sweep_span(report, [*jobs, report]) == 20
    assert stage_times.gamma_sweep_span(report, [report]) == 40


def test_runs_name_their_dvc_stage():
    def run(stage, **params):
        return stage_times.Run("id", stage, 0, 1, "FINISHED", params=params)

    assert stage_times.dvc_stage(run("evaluate/action"), DAG + ["evaluate_adapt@action"]) == "evaluate_adapt@action"
    assert stage_times.dvc_stage(run("generate", out="reports/generate/goal.npz"), DAG) == "generate@goal"
    assert stage_times.dvc_stage(run("generate"), DAG) is None  # a `primal generate` by hand
    assert stage_times.dvc_stage(run("adapt/finetune_target"), None) == "adapt@finetune_target"  # no DAG known


def test_no_store_or_tracking_disabled_writes_a_one_line_report(tmp_path, monkeypatch):
    monkeypatch.setattr(stage_times, "dvc_stages", lambda root: (DAG, []))
    db = tmp_path / "none" / "mlflow.db"
    rep = stage_times.run(cfg_for(f"sqlite:///{db}", "primal"), tmp_path)
    assert not db.exists()  # reading never creates a store
    assert rep["stages"] == [] and "no MLflow store" in rep["note"]
    md = (tmp_path / "reports/stage_times.md").read_text()
    assert md.count("\n") == 1 and "no MLflow store" in md

    rep = stage_times.run(cfg_for(f"sqlite:///{db}", "primal", "tracking.enabled=false"), tmp_path)
    assert "tracking is disabled" in (tmp_path / "reports/stage_times.md").read_text()
    assert json.loads((tmp_path / "reports/stage_times.json").read_text())["note"] == rep["note"]


def test_a_missing_experiment_is_reported(store, tmp_path, monkeypatch):
    monkeypatch.setattr(stage_times, "dvc_stages", lambda root: (DAG, []))
    rep = stage_times.run(cfg_for(store, "never_created"), tmp_path)
    assert "no MLflow experiment 'never_created'" in rep["note"]


def test_relative_sqlite_paths_are_the_repository_roots(tmp_path):
    assert stage_times.sqlite_path("sqlite:///mlflow.db", tmp_path) == tmp_path / "mlflow.db"
    assert stage_times.sqlite_path("sqlite:////abs/m.db", tmp_path) == Path("/abs/m.db")
    assert stage_times.store_uri("http://localhost:5000", tmp_path) == ("http://localhost:5000", None)


def test_the_dvc_stage_list(tmp_path):
    from dvc.repo import Repo

    assert stage_times.dvc_stages(tmp_path) == (None, [])  # not a DVC repository
    Repo.init(str(tmp_path), no_scm=True).close()
    (tmp_path / "dvc.yaml").write_text(
        "stages:\n  a:\n    cmd: echo a\n  b:\n    foreach: [x, y]\n    do:\n      cmd: echo ${item}\n"
        "  c:\n    matrix:\n      p: [u]\n      m: [v, w]\n    cmd: echo ${item.p}\n"
        "  e:\n    frozen: true\n    cmd: echo e\n")
    (tmp_path / "diagnostics").mkdir()  # another dvc.yaml: not what `dvc repro` runs
    (tmp_path / "diagnostics" / "dvc.yaml").write_text("stages:\n  d:\n    wdir: ..\n    cmd: echo d\n")
    assert stage_times.dvc_stages(tmp_path) == (["a", "b@x", "b@y", "c@u-v", "c@u-w"], ["e"])


def test_an_evaluate_part_is_a_run_of_its_own(store, tmp_path, monkeypatch):
    from primal.stages import evaluation

    monkeypatch.setattr(evaluation, "evaluate_models", lambda cfg, protocols, root: None)
    evaluation.run(cfg_for(store, "parts", "eval.protocol=cbg", "eval.part=dart"), tmp_path)
    monkeypatch.setattr(stage_times, "dvc_stages", lambda root: (["evaluate@dart", "gather@cbg"], []))
    rep = stage_times.run(cfg_for(store, "parts"), tmp_path)
    assert [r["stage"] for r in rep["stages"]] == ["evaluate@dart"] and rep["not_tracked"] == ["gather@cbg"]
