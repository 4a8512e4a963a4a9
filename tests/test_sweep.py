"""Hydra sweeps: a 2-job joblib multirun grouped under one parent MLflow run; other launchers compose."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from fakes import run_pipeline, write_fake_store
from primal.tracking import flatten

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow
KINDS = ("incontext", "adaln")


def run(args: list[str], timeout: int = 240) -> str:
    return run_pipeline("pretrain.py", *args, timeout=timeout)


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    """Run `pretrain.py -m model=incontext,adaln` (smoke profile, joblib launcher) in a temp dir."""
    tmp = tmp_path_factory.mktemp("sweep")
    write_fake_store(tmp / "store")
    run(["-m", "profile=smoke", f"model={','.join(KINDS)}", f"data.store_dir={tmp}/store",
         f"data.report_dir={tmp}/reports", f"train.ckpt_dir={tmp}/${{train.variant}}/ckpt",
         f"train.out_dir={tmp}/${{train.variant}}/out", f"train.report_dir={tmp}/${{train.variant}}/report",
         f"tracking.uri=sqlite:///{tmp}/mlflow.db", f"hydra.sweep.dir={tmp}/multirun"])
    return tmp


def test_multirun_uses_joblib_and_finishes_both_jobs(sweep):
    hydra_cfg = yaml.safe_load((sweep / "multirun/multirun.yaml").read_text())["hydra"]
    assert hydra_cfg["launcher"]["_target_"].endswith("JoblibLauncher")
    assert hydra_cfg["launcher"]["n_jobs"] == 2
    for kind in KINDS:
        assert (sweep / f"{kind}_15f/out/model.ckpt").exists(), kind
        assert (sweep / f"{kind}_15f/report/metrics.json").exists(), kind
    assert sorted(p.name for p in (sweep / "multirun").iterdir() if p.is_dir()) == ["0", "1"]


def test_jobs_are_children_of_the_sweep_parent_run_with_the_resolved_config(sweep):
    from mlflow.tracking import MlflowClient

    client = MlflowClient(f"sqlite:///{sweep}/mlflow.db")
    parent_id = (sweep / "multirun/mlflow_parent_run_id").read_text().strip()
    parent = client.get_run(parent_id)
    assert parent.data.tags.get("primal.kind") == "sweep"
    assert parent.info.status == "FINISHED"  # closed by the callback at the end of the multirun
    runs = client.search_runs([parent.info.experiment_id])
    children = {r.data.tags.get("primal.stage"): r for r in runs if r.info.run_id != parent_id}
    assert sorted(children) == sorted(f"pretrain/{k}_15f" for k in KINDS)
    for kind in KINDS:
        run_ = children[f"pretrain/{kind}_15f"]
        assert run_.data.tags["mlflow.parentRunId"] == parent_id
        assert run_.info.status == "FINISHED"
        # the job's resolved config (written next to its model) was logged as params (Lightning's
        # logger adds the module's hyper-parameters as "model/...", "train/..." besides)
        cfg = yaml.safe_load((sweep / f"{kind}_15f/out/config.yaml").read_text())
        expected = {k: str(v) for k, v in flatten(cfg).items()}
        assert {k: run_.data.params.get(k) for k in expected} == expected
        assert run_.data.params["model.kind"] == kind
        assert run_.data.params["data.store_dir"] == f"{sweep}/store"
        assert run_.data.params["profile_name"] == "smoke"
        assert "train/loss" in run_.data.metrics


def test_submitit_local_launcher_composes_on_the_command_line():
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    out = run(["hydra/launcher=local", "--cfg", "hydra", "--package", "hydra.launcher"], timeout=120)
    launcher = yaml.safe_load(out)  # the hydra.launcher node only
    assert launcher["_target_"] == "hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher"
    assert "n_jobs" not in launcher  # joblib's keys stay with the joblib launcher


@pytest.mark.parametrize("name,target", [("slurm", "SlurmLauncher"), ("joblib", "JoblibLauncher"),
                                         ("parallel", "JoblibLauncher")])
def test_launcher_configs_compose(name, target):
    """The other launcher choices compose too (in-process; nothing is launched)."""
    if name == "slurm":
        pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=[f"hydra/launcher={name}"], return_hydra_config=True)
    assert cfg.hydra.launcher._target_.endswith(target)
