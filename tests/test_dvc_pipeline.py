"""`dvc repro` end to end with profile=smoke on a temporary copy of the repository."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from primal.body.models import MannequinBody
from primal.data.loading import load_motion
from primal.models.checkpoint import load_trained

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def sh(cmd: list[str], cwd: Path, timeout: int = 900) -> str:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}", "OMP_NUM_THREADS": "1",
           "DVC_NO_ANALYTICS": "1", "MLFLOW_DISABLE_TELEMETRY": "true", "PYTHONPATH": str(cwd / "src")}
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{' '.join(cmd)} failed:\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out.stdout


@pytest.fixture(scope="module")
def repo(tmp_path_factory) -> Path:
    """A copy of the tracked (and untracked, not ignored) files, as a fresh git repo, profile smoke."""
    dst = tmp_path_factory.mktemp("repo")
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.split()
    for f in files:
        if (ROOT / f).is_file():
            (dst / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, dst / f)
    for stale in ("dvc.lock", "diagnostics/dvc.lock"):
        (dst / stale).unlink(missing_ok=True)
    params = yaml.safe_load((dst / "params.yaml").read_text())
    params["profile"] = "smoke"
    params["demo"] = {"num_steps": 10, "mode": "projection", "w_move": 50.0, "w_facing": 25.0}
    (dst / "params.yaml").write_text(yaml.safe_dump(params))
    sh(["git", "init", "-q"], dst)
    return dst


def mlflow_runs(db: Path) -> dict[str, str]:
    """{run name: status} of the experiment ``primal`` in an MLflow sqlite store."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{db}")
    exp = client.get_experiment_by_name("primal")
    return {r.info.run_name: r.info.status for r in client.search_runs([exp.experiment_id], max_results=1000)}


def test_dvc_repro_smoke_then_noop(repo):
    sh(["dvc", "repro"], repo, timeout=1800)
    report = yaml.safe_load((repo / "reports/data/data_report.json").read_text())
    assert report["accepted"] > 0 and report["frames"]["test"] > 0 and report["rejected_count"] == 0
    assert "synthetic" in report["data"] and report["root"] == "data/raw/synthetic"  # no machine-specific path
    smoke_steps = yaml.safe_load((repo / "conf/profile/smoke.yaml").read_text())["train"]["max_steps"]
    for variant in ("incontext_15f", "adaln_15f", "incontext_8f", "dip", "dart"):
        trained = load_trained(repo / f"models/{variant}/model.ckpt")  # loads without Lightning or pickle
        assert trained.hparams["train"]["max_steps"] == smoke_steps
        metrics = json.loads((repo / f"reports/pretrain/{variant}/metrics.json").read_text())
        assert metrics["steps"] == smoke_steps and np.isfinite(metrics["loss"])
    runs = mlflow_runs(repo / "mlflow.db")  # every stage is a finished MLflow run
    for stage in ("synthesize", "prepare", "pretrain/incontext_15f", "evaluate/realism", "generate", "tables"):
        assert runs.get(f"primal/{stage}") == "FINISHED", (stage, runs)
    assert "primal/pretrain/incontext_15f_long" not in runs  # stage pretrain_long is frozen: restored, never run
    fid = json.loads((repo / "reports/diagnostics/fidelity/fidelity.json").read_text())
    # the pipeline's model, its training budget and the temperatures; the other causes and the recipes: diagnostics/
    assert {r["group"] for r in fid["rows"]} == {"pipeline", "training budget", "temperature"}
    free = {"temperature": 1.25, "temperature_from_t": 40}  # conf/sampler/free_motion.yaml: the motor model's
    assert [r["sampler"] != free for r in fid["rows"]] == [r["group"] == "temperature" for r in fid["rows"]]
    pipeline = [r for r in fid["rows"] if r["group"] == "pipeline"]  # params.yaml's motor_model: frozen, in git
    assert [r["checkpoint"] for r in pipeline] == ["models/incontext_15f_long/model.ckpt"]
    budget = [r["setting"] for r in fid["rows"] if r["group"] == "training budget"]
    assert budget == ["incontext_15f after 2 steps", "incontext_15f after 4 steps", "incontext_15f after 6 steps",
                      "raw weights (no EMA)"], budget
    # every step of the DAG's 6-step run (another model than the pipeline row's) + the motor model's raw weights
    assert all(r["num_sequences"] > 0 for r in fid["rows"])
    assert "real_seeds" not in fid  # the real clips lie outside the repository: pipelines/real_seeds.py, no stage
    assert all(set(r["transitions"]) >= {"start", "stop", "moving_share"} for r in fid["rows"])
    assert {r["group"] for r in fid["rows"] if "restarts" in r} == {"pipeline", "temperature"}
    hot = [r["sampler"] for r in fid["rows"] if r["group"] == "temperature"]  # dvc.yaml's: plain DDPM, x1.5 on t >= 40
    assert hot == [{"temperature": 1.0, "temperature_from_t": 0}, {"temperature": 1.5, "temperature_from_t": 40}]
    assert fid["transitions_data"]["standing"] + fid["transitions_data"]["moving"] > 0
    assert (repo / "reports/diagnostics/fidelity/transitions.md").is_file()
    for demo in ("impulse", "goal"):  # the README's `primal generate` demos: 8 s, read back by our reader
        motion = load_motion(repo / f"reports/generate/{demo}.npz", MannequinBody())
        assert motion.transl.shape == (240, 3) and np.isfinite(motion.transl).all()
        summary = json.loads((repo / f"reports/generate/{demo}.json").read_text())
        assert summary["timing"]["frames"] == 240 and len(summary["motion"]) == 1
    assert json.loads((repo / "reports/generate/impulse.json").read_text())["impulse"] == "left_kick"
    assert json.loads((repo / "reports/generate/goal.json").read_text())["config"]["goal"]["speed"] == 1.0
    check_adaptation(repo, runs)
    again = sh(["dvc", "repro"], repo)
    assert "Running stage" not in again, again
    metrics = sh(["dvc", "metrics", "show"], repo)
    assert "incontext_15f" in metrics and "accepted" in metrics
    check_recipes(repo)


def check_recipes(repo: Path) -> None:
    """The diagnostics outside the default repro: three recipe pretrainings and their fidelity rows,
    the fidelity study's other causes, the protocols on each runtime, the CBG studies and the CFG sweep, on top of the main DAG's
    outputs (nothing of it re-runs)."""
    out = sh(["dvc", "repro", "diagnostics/dvc.yaml"], repo, timeout=1800)
    ran = {line.split("'")[1] for line in out.splitlines() if line.startswith("Running stage")}
    assert ran == {f"diagnostics/dvc.yaml:{s}" for s in ("pretrain@incontext_15f_release",
                   "pretrain@incontext_15f_fk_unscaled", "pretrain@incontext_15f_cosine", "fidelity_recipes",
                   "fidelity_causes", "runtimes", "cbg_weights", "cbg_long", "gamma_sweep")}, ran
    study = json.loads((repo / "reports/diagnostics/cbg_weights/cbg_weights.json").read_text())
    assert {(r["model"], r["w_move"]) for r in study["rows"]} == {(m, w) for m in ("incontext_15f", "adaln_15f")
                                                                 for w in (0.0, 50.0)}
    long = json.loads((repo / "reports/diagnostics/cbg_long/cbg_long.json").read_text())
    assert set(long) == {"gradient", "projection"}
    assert all(set(m["models"]) == {"incontext_15f", "adaln_15f"} for m in long.values())
    sweep = json.loads((repo / "reports/diagnostics/gamma_sweep/gamma_sweep.json").read_text())
    assert [(r["gamma"], r["method"]) for r in sweep["rows"]] == [(0.0, "controlnet"), (1.0, "controlnet")]
    runs = mlflow_runs(repo / "mlflow.db")
    for stage in ("sweep/evaluate_adapt", "gamma_sweep/gamma_0", "gamma_sweep/gamma_1", "gamma_sweep/report"):
        assert runs.get(f"primal/{stage}") == "FINISHED", (stage, runs)
    fid = json.loads((repo / "reports/diagnostics/fidelity_recipes/fidelity.json").read_text())
    recipes = [r for r in fid["rows"] if r["group"] == "training recipe"]
    assert [r["setting"] for r in recipes] == ["incontext_15f_release", "incontext_15f_fk_unscaled",
                                               "incontext_15f_cosine"]
    assert all("restarts" in r and r["num_sequences"] > 0 for r in recipes)
    assert {r["group"] for r in fid["rows"]} == {"pipeline", "training recipe"}
    causes = json.loads((repo / "reports/diagnostics/fidelity_causes/fidelity.json").read_text())["rows"]
    assert {r["group"] for r in causes} == {"pipeline", "sampler", "post-processing", "seed velocity", "exposure"}
    assert all(r["sampler"] == causes[0]["sampler"] and r["num_sequences"] > 0 for r in causes)  # no temperature
    # row: every cause samples at the pipeline row's temperature
    rt = json.loads((repo / "reports/diagnostics/runtimes/runtimes.json").read_text())
    assert {(r["model"], r["protocol"], r["runtime"]) for r in rt["rows"]} == {
        (m, p, r) for m in ("incontext_15f", "adaln_15f") for p in ("realism", "impulses")
        for r in ("torch", "onnx-int8", "torch, seed 1", "torch, seed 2")}  # the reference at the spread seeds too
    assert {r["verdict"] for r in rt["rows"] if r["runtime"].startswith("torch, seed")} == {"seed spread"}


def check_adaptation(repo: Path, runs: dict[str, str]) -> None:
    """The adaptation stages: labelled data, classifier, six adaptors, both protocols, the sweep, the tables."""
    from primal.eval.action_classifier import load_classifier
    from primal.models.adapt.checkpoint import load_adaptor

    data = json.loads((repo / "reports/adapt/data/data_report.json").read_text())
    assert data["synthetic"] is True and data["labels"] == ["jump", "kick", "punch", "run", "walk"]
    _, clf = load_classifier(repo / "models/classifier/classifier.pt")
    assert clf["labels"] == data["labels"]
    base = repo / "models/incontext_15f/model.ckpt"
    for method in ("controlnet", "omnicontrolnet", "finetune"):
        for control in ("action", "target"):
            _, meta = load_adaptor(repo / f"models/adapt/{method}_{control}/adaptor.pt", base_checkpoint=base)
            assert (meta["method"], meta["control"]) == (method, control)
    for protocol, key in (("action", "r_precision"), ("target", "target_error")):
        m = json.loads((repo / f"reports/eval/{protocol}/metrics.json").read_text())
        assert m["order"] == ["controlnet", "omnicontrolnet", "finetune", "base"], m["order"]
        assert all(m["models"][k][key] is not None for k in m["order"])
    for table in ("table3_action", "target_reaching"):
        text = (repo / f"reports/tables/{table}.md").read_text()
        assert "ControlNet (ours)" in text and "Base model (no adaptor)" in text and "Profile: smoke" in text
    for stage in ("prepare_actions", "classifier", "adapt/controlnet_action", "adapt/finetune_target",
                  "evaluate/action", "evaluate/target"):
        assert runs.get(f"primal/{stage}") == "FINISHED", (stage, runs)
