"""The diagnostics' one context (primal.diagnostics.context) and the thin entry points that use it."""
from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest
import torch

from fakes import diagnostics_config, diagnostics_workspace
from primal.diagnostics.context import make_context, not_paper
from primal.diagnostics.outputs import write_outputs
from primal.eval.protocols import random_betas
from primal.report.tables import NOT_PAPER, Table

ROOT = Path(__file__).resolve().parents[1]
ENTRY_POINTS = ("fidelity", "real_seeds", "cbg_weights", "cbg_long", "gamma_sweep")


def test_context_holds_states_betas_metrics_and_data(tmp_path):
    ws = diagnostics_workspace(tmp_path)
    cfg = diagnostics_config()
    ctx = make_context(cfg, ws, {"SFU": 2}, 45, num_betas=10, metrics={"control_start_frame": 7})
    assert len(ctx.states) == 2 and ctx.states.chunk_frames == 45
    assert torch.equal(ctx.betas, random_betas(2, 10, float(cfg.eval.betas_std), int(cfg.eval.seed)))
    assert ctx.metric_cfg.control_start_frame == 7 and ctx.metric_cfg.fps == cfg.eval.metrics.fps
    assert (ctx.device, ctx.seed, ctx.profile) == ("cpu", 0, "smoke")
    assert ctx.data == "embedded synthetic (not AMASS)" and ctx.notes == [NOT_PAPER]
    assert ctx.store("test") is ctx.store("test") and len(ctx.store("train")) == 3
    assert ctx.relative(ws / "models" / "x.ckpt") == "models/x.ckpt" and ctx.relative("/elsewhere/y") == "/elsewhere/y"
    assert ctx.pose_distance is None and ctx.models == []


def test_context_without_states_and_the_paper_note(tmp_path):
    ws = diagnostics_workspace(tmp_path, data="AMASS")
    ctx = make_context(diagnostics_config(), ws)
    assert ctx.states is None and ctx.betas is None and ctx.notes == []
    assert not_paper("embedded synthetic (not AMASS)") == [NOT_PAPER] and not_paper("AMASS") == []


def test_context_builds_the_pose_distance_and_loads_the_models(tmp_path):
    ws = diagnostics_workspace(tmp_path, models=("incontext_15f",))
    ctx = make_context(diagnostics_config(), ws, {"SFU": 1}, 36, pose_distance=True, models=["incontext_15f"],
                       num_steps=2)
    assert [m.name for m in ctx.models] == ["incontext_15f"]
    assert ctx.relative(ctx.models[0].checkpoint) == "models/incontext_15f/model.ckpt"
    assert ctx.models[0].num_steps == 2 and ctx.pose_distance is not None
    with pytest.raises(FileNotFoundError, match="adaln_15f"):
        ctx.load_models(["adaln_15f"], 2)


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_context_refuses_an_absent_device(tmp_path):
    ws = diagnostics_workspace(tmp_path)
    with pytest.raises(RuntimeError, match="cuda"):
        make_context(diagnostics_config("device=cuda"), ws)


@pytest.mark.parametrize("name", ENTRY_POINTS)
def test_entry_points_compose_and_call_one_library_function(name):
    path = ROOT / "pipelines" / f"{name}.py"
    text = path.read_text()
    assert len(text.splitlines()) <= 60 and "sys.path" not in text and "E402" not in text
    imported = {n.module for n in ast.walk(ast.parse(text)) if isinstance(n, ast.ImportFrom)}
    hydra_config = {"hydra.core.hydra_config"} if name == "gamma_sweep" else set()  # the overrides it forwards
    assert imported == {"pathlib", "omegaconf", "primal.diagnostics"} | hydra_config  # no other entry point
    assert f"{name}.run(cfg, ROOT" in text


def test_the_diagnostics_config_group():
    cfg = diagnostics_config()
    names = {"cbg_weights", "cbg_long", "fidelity", "real_seeds", "corpus_coverage", "runtimes"}
    assert set(cfg.diagnostics) == names
    assert not {"cbg_weights", "cbg_long", "fidelity"} & set(cfg.eval)
    for name in names:
        assert cfg.diagnostics[name].out_dir == f"reports/diagnostics/{name}"
    assert cfg.eval.action.sweep_dir == "reports/diagnostics/gamma_sweep"
    r = cfg.diagnostics.real_seeds
    assert r.num_frames == cfg.diagnostics.fidelity.num_frames == 45  # the smoke profile's, through the interpolation
    assert list(r.clips) == ["bvh/deep-motion-editing_example.bvh", "missing.bvh"]


class _Run:
    def __init__(self):
        self.logged = []

    def log_artifact(self, path, artifact_dir):
        self.logged.append((Path(path).name, artifact_dir))


def test_outputs_replace_the_folder_at_once_and_log_what_is_named(tmp_path):
    out = tmp_path / "diag"
    run = _Run()
    table = Table("t", "A table", ["a", "b"], [[1, 2.5]], ["d", ".1f"], "caption")
    write_outputs(out, run, "diagnostics", tables=[table], documents={"t.json": {"b": 1, "a": [1.5]}},
                  extra=lambda d: (d / "fig.png").write_bytes(b"png"), log=["t.md", "t.json"])
    assert sorted(p.name for p in out.iterdir()) == ["fig.png", "t.csv", "t.json", "t.md", "t.tex"]
    assert (out / "t.json").read_text() == '{\n  "a": [\n    1.5\n  ],\n  "b": 1\n}\n'
    assert run.logged == [("t.md", "diagnostics"), ("t.json", "diagnostics")]

    def broken(d):
        raise RuntimeError("figure failed")
    with pytest.raises(RuntimeError, match="figure failed"):
        write_outputs(out, run, "diagnostics", tables=[table], documents={"t.json": {"new": True}}, extra=broken)
    assert json.loads((out / "t.json").read_text()) == {"a": [1.5], "b": 1}   # the old outputs, untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["diag"] and len(run.logged) == 2
