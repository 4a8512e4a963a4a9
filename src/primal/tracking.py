"""MLflow tracking used by every stage: a sqlite store by default, any MLflow URI by config."""
from __future__ import annotations

import json
import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mapping -> {"a.b.c": value} (lists become JSON strings)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, key + "."))
        else:
            out[key] = json.dumps(v) if isinstance(v, (list, tuple)) else v
    return out


class Tracker:
    """A thin handle on one MLflow run (or a no-op when tracking is disabled)."""

    def __init__(self, client=None, run_id: str | None = None) -> None:
        self.client, self.run_id = client, run_id

    @property
    def enabled(self) -> bool:
        return self.client is not None

    def log_params(self, params: Mapping[str, Any]) -> None:
        if self.enabled:
            from mlflow.entities import Param

            flat = [Param(k, str(v)[:6000]) for k, v in flatten(params).items()]
            for i in range(0, len(flat), 100):
                self.client.log_batch(self.run_id, params=flat[i : i + 100])

    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        if self.enabled:
            import time

            from mlflow.entities import Metric

            ts = int(time.time() * 1000)
            ms = [Metric(k, float(v), ts, step or 0) for k, v in flatten(metrics).items()
                  if isinstance(v, (int, float)) and not isinstance(v, bool)]
            if ms:
                self.client.log_batch(self.run_id, metrics=ms)

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        if self.enabled and Path(path).exists():
            self.client.log_artifact(self.run_id, str(path), artifact_path)

    def log_dict(self, d: Mapping[str, Any], name: str) -> None:
        if self.enabled:
            self.client.log_dict(self.run_id, dict(d), name)

    def set_tags(self, tags: Mapping[str, Any]) -> None:
        if self.enabled:
            for k, v in tags.items():
                self.client.set_tag(self.run_id, k, str(v))


def _client(uri: str):
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)


def start_parent_run(uri: str, experiment: str, run_name: str) -> str:
    """Create a parent run (for a sweep) and return its id."""
    client = _client(uri)
    exp_id = _experiment_id(client, experiment)
    return client.create_run(exp_id, run_name=run_name, tags={"primal.kind": "sweep"}).info.run_id


def end_run(uri: str, run_id: str, status: str = "FINISHED") -> None:
    _client(uri).set_terminated(run_id, status=status)


def _experiment_id(client, name: str) -> str:
    exp = client.get_experiment_by_name(name)
    return exp.experiment_id if exp is not None else client.create_experiment(name)


@contextmanager
def tracked_run(uri: str, experiment: str, run_name: str, params: Mapping[str, Any] | None = None,
                tags: Mapping[str, Any] | None = None, parent_run_id: str | None = None,
                enabled: bool = True) -> Iterator[Tracker]:
    """Open an MLflow run for the block; marks it FAILED if the block raises."""
    if not enabled:
        yield Tracker()
        return
    client = _client(uri)
    all_tags = {k: str(v) for k, v in (tags or {}).items()}
    if parent_run_id:
        all_tags["mlflow.parentRunId"] = parent_run_id
    run = client.create_run(_experiment_id(client, experiment), run_name=run_name, tags=all_tags)
    tracker = Tracker(client, run.info.run_id)
    if params:
        tracker.log_params(params)
    try:
        yield tracker
    except BaseException:
        client.set_terminated(run.info.run_id, status="FAILED")
        raise
    client.set_terminated(run.info.run_id, status="FINISHED")
