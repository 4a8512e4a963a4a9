"""The CBG diagnostics (primal.diagnostics.cbg_weights, cbg_long) on a fake store with an untrained tiny model."""
from __future__ import annotations

import json

import pytest

from fakes import diagnostics_config, diagnostics_workspace
from primal.diagnostics import cbg_long, cbg_weights


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    return diagnostics_workspace(tmp_path_factory.mktemp("cbg"), models=("incontext_15f",))


def test_cbg_weights_one_row_per_model_k_and_weight(workspace):
    cfg = diagnostics_config("diagnostics.cbg_weights.models=[incontext_15f]", "diagnostics.cbg_weights.num_steps=[1,2]",
                             "diagnostics.cbg_weights.w_move=[0.0,50.0]")
    cbg_weights.run(cfg, workspace)
    out = workspace / "reports" / "diagnostics" / "cbg_weights"
    assert {p.name for p in out.iterdir()} == {f"cbg_weights.{e}" for e in ("md", "csv", "tex", "json")}
    report = json.loads((out / "cbg_weights.json").read_text())
    assert [(r["num_steps"], r["w_move"], r["w_facing"]) for r in report["rows"]] == [
        (1, 0.0, 0.0), (1, 50.0, 25.0), (2, 0.0, 0.0), (2, 50.0, 25.0)]
    assert report["checkpoints"] == {"incontext_15f": "models/incontext_15f/model.ckpt"}
    assert report["settings"]["guidance_mode"] == "gradient" and report["settings"]["unguided_reference"] is False
    text = (out / "cbg_weights.md").read_text()
    assert "NOT a reproduction" in text and "w_facing = 0.5 x w_move" in text and "1 initial states" in text


def test_cbg_long_each_mode_and_the_unguided_reference(workspace):
    cfg = diagnostics_config("diagnostics.cbg_long.models=[incontext_15f]", "eval.num_steps=1", "eval.ard.max_poses=50")
    cbg_long.run(cfg, workspace)
    out = workspace / "reports" / "diagnostics" / "cbg_long"
    results = json.loads((out / "cbg_long.json").read_text())
    assert set(results) == {"gradient", "projection"}
    assert set(results["gradient"]["unguided"]) == {"incontext_15f"} and not results["projection"]["unguided"]  # once
    assert results["gradient"]["num_frames"] == 45
    text = (out / "cbg_long.md").read_text()
    assert "control errors over the last 10 frames" in text and "InContext: models/incontext_15f/model.ckpt" in text
    assert sum(line.startswith("| InContext |") for line in text.splitlines()) == 3  # gradient, projection, none
