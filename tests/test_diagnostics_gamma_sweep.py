"""The CFG-scale sweep (primal.diagnostics.gamma_sweep) on fake sweep parts: no multirun, no model."""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

import primal.diagnostics.gamma_sweep as gamma_sweep
from adapt_fakes import action_metrics
from fakes import diagnostics_config


def parts(gammas=(0.0, 1.0)) -> dict[float, dict]:
    out = {}
    for g in gammas:
        m = action_metrics()
        m.update(gamma=g, initial_states={"total": 4}, data="embedded synthetic (not AMASS)", base_checkpoint="b.ckpt")
        out[g] = m
    return out


def test_rows_and_table_of_the_parts():
    rows = gamma_sweep.sweep_rows(parts())
    assert [(r["gamma"], r["method"]) for r in rows] == [(0.0, "controlnet"), (0.0, "base"), (1.0, "controlnet"),
                                                         (1.0, "base")]
    assert rows[0]["r_precision"] == 0.75 and rows[0]["r_precision_kick"] == 1.0
    table = gamma_sweep.sweep_table(rows, parts()[1.0], 1000.0)
    assert table.columns[:5] == ["γ", "Method", "R-prec. ↑", "R-prec. kick", "R-prec. walk"]
    assert table.rows[0][-2] == rows[0]["ard"] * 1000.0 and "4 initial states x 2 actions" in table.caption


def test_the_sweep_runs_one_multirun_with_the_callers_overrides(tmp_path, monkeypatch):
    seen = {}

    def fake_run(cmd, check, cwd):
        seen.update(cmd=cmd, cwd=cwd)
        out = Path(next(a for a in cmd if a.startswith("eval.sweep_out=")).split("=", 1)[1])
        for g, m in parts().items():
            (out / f"gamma_{g:g}").mkdir(parents=True)
            (out / f"gamma_{g:g}" / "metrics.json").write_text(json.dumps(m))

    monkeypatch.setattr(subprocess, "run", fake_run)
    cfg = diagnostics_config("eval.action.sweep_gammas=[0.0,1.0]")
    gamma_sweep.run(cfg, tmp_path, ["profile=smoke", "eval.protocol=realism", "eval.sweep_out=x", "device=cpu"])
    cmd = seen["cmd"]
    assert cmd[1] == str(tmp_path / "pipelines/evaluate_adapt.py") and seen["cwd"] == tmp_path
    assert cmd[2:6] == ["-m", "profile=smoke", "device=cpu", "eval.protocol=action"]  # the caller's, minus protocol/out
    assert "eval.action.gamma=0,1" in cmd
    out = tmp_path / "reports" / "diagnostics" / "gamma_sweep"
    assert {p.name for p in out.iterdir()} == {f"gamma_sweep.{e}" for e in ("md", "csv", "tex", "json", "png")}
    report = json.loads((out / "gamma_sweep.json").read_text())
    assert report["gammas"] == [0.0, 1.0] and len(report["rows"]) == 4 and report["profile"] == "smoke"
    assert not list((tmp_path / "reports" / "diagnostics").glob(".gamma_sweep.*"))  # the parts are gone
