"""Diagnostic ``runtimes`` (primal.diagnostics.runtimes): the protocols on each runtime, side by side,
each runtime's change against the torch reference and the tolerance verdict."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("onnxruntime")

from fakes import diagnostics_config, diagnostics_workspace  # noqa: E402
from primal.diagnostics import runtimes  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def test_runtimes_compares_every_model_and_protocol_with_the_reference(tmp_path):
    ws = diagnostics_workspace(tmp_path, models=("incontext_15f", "adaln_15f"))
    runtimes.run(diagnostics_config("diagnostics.runtimes.runtimes=[torch,onnx]", "diagnostics.runtimes.spread_seeds=[1]",
                                    f"eval.impulses.file={ROOT / 'conf/control/impulses.yaml'}"), ws)
    out = ws / "reports" / "diagnostics" / "runtimes"
    assert {p.name for p in out.iterdir()} == {f"runtimes.{e}" for e in ("md", "csv", "tex", "json")}
    report = json.loads((out / "runtimes.json").read_text())
    rows = report["rows"]
    assert [(r["model"], r["protocol"], r["runtime"]) for r in rows] == [
        (m, p, r) for p in ("realism", "impulses") for r in ("torch", "onnx", "torch, seed 1")
        for m in ("incontext_15f", "adaln_15f")]
    assert report["spread_seeds"] == [1]
    for r in rows:
        assert r["num_sequences"] > 0 and 0 <= r["asr"] <= 1 and r["jitter_pelvis"] > 0
        if r["runtime"] == "torch":
            assert r["verdict"] == "reference" and r["asr_change"] in (0, None) and r["seed"] == 0
        elif r["runtime"] == "torch, seed 1":  # other states and noise: a spread, never a verdict
            assert r["verdict"] == "seed spread" and r["seed"] == 1
        else:  # float32 graphs follow the module: well within the tolerances
            assert r["verdict"] in ("within", "—") and abs(r["asr_change"] or 0) < 0.02
    assert report["tolerances"] == {"asr": 0.10, "speed_6_8s": 0.05}
    text = (out / "runtimes.md").read_text()
    assert "Reference: torch" in text and "| onnx |" in text


def test_a_verdict_needs_both_changes_within_their_tolerance():
    assert runtimes.verdict({"asr_change": 0.09, "speed_change": -0.04}) == "within"
    assert runtimes.verdict({"asr_change": 0.11, "speed_change": 0.0}) == "outside"
    assert runtimes.verdict({"asr_change": 0.0, "speed_change": 0.06}) == "outside"
    assert runtimes.verdict({"asr_change": None, "speed_change": None}) == "—"
    assert runtimes.relative_change(1.1, 1.0) == pytest.approx(0.1) and runtimes.relative_change(1.0, 0.0) is None


def test_one_runtime_is_refused(tmp_path):
    ws = diagnostics_workspace(tmp_path)
    with pytest.raises(ValueError, match="a reference and at least one more"):
        runtimes.run(diagnostics_config("diagnostics.runtimes.runtimes=[torch]"), ws)
