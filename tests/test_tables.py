"""Tables from hand-written metric files: all three in Markdown, CSV and LaTeX, with the paper's
numbers next to ours, the ground-truth row and a caption naming profile, data, checkpoints, steps."""
from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from adapt_fakes import action_metrics, target_metrics
from primal.eval.metrics import MetricConfig
from primal.report.tables import (GT_LABEL, NOT_PAPER, PAPER_NUMBERS, build_table, deviations_text, gt_label,
                                  Table, render_tables, setting_deviations)

ROOT = Path(__file__).resolve().parents[1]
DATA = "embedded synthetic (not AMASS)"


def _row(asr, ancr, ard, n, **extra):
    return {"asr": asr, "asr_gmd": asr + 0.1, "ancr": ancr, "ard": ard, "num_sequences": n, **extra}


def _model(asr, ancr, ard, n, name, steps=10, **extra):
    return {**_row(asr, ancr, ard, n, **extra), "checkpoint": f"models/{name}/model.ckpt", "num_steps": steps,
            "required_frames": 2}


def _common(protocol, frames, subsets):
    return {"protocol": protocol, "profile": "cpu", "data": DATA, "num_frames": frames, "seed": 0,
            "spacing": "trailing", "ema": True, "metric_config": MetricConfig().to_dict(),
            "ard_model": {"unit_note": "rad/joint: geodesic distance to the nearest of 20000 training poses "
                                       "(licence-free PoseManifold), not the paper's NRDF distance"},
            "initial_states": {"chunk_frames": frames, "total": sum(c["selected"] for c in subsets.values()),
                               "subsets": subsets}}


def metric_files() -> dict[str, dict]:
    realism = {**_common("realism", 240, {"HumanEva": {"requested": 16, "available": 20, "selected": 16},
                                          "SFU": {"requested": 32, "available": 30, "selected": 30}}),
               "models": {"incontext_15f": _model(0.031, 1.0, 0.0123, 46, "incontext_15f"),
                          "adaln_15f": _model(0.045, 0.99, 0.02, 46, "adaln_15f", non_finite=2)},
               "skipped": {"dip": "models/dip/model.ckpt not found"},
               "ground_truth": _row(0.006, 1.0, 0.0176, 46)}
    impulses = {**_common("impulses", 90, {"SFU": {"requested": 15, "available": 96, "selected": 15}}),
                "impulses": ["left_kick", "right_kick", "run_forward", "flip_back", "roll_forward"],
                "models": {"incontext_15f": _model(0.09, 0.98, 0.03, 75, "incontext_15f"),
                           "incontext_8f": _model(0.12, 0.97, 0.04, 75, "incontext_8f"),
                           "dart": _model(0.2, 0.9, 0.05, 75, "dart", steps=10)},
                "skipped": {}, "ground_truth": _row(0.004, 1.0, 0.017, 15)}
    by_speed = lambda a, b: {"1": {"velocity_error": a}, "4": {"velocity_error": b}}  # noqa: E731
    cbg = {**_common("cbg", 90, {"SFU": {"requested": 8, "available": 96, "selected": 8}}),
           "conditions": {"directions_deg": [0, 90, 180, 270], "speeds": [1.0, 4.0], "start_frame": 30},
           "models": {"incontext_15f": _model(0.02, 1.0, 0.03, 64, "incontext_15f", velocity_error=0.5,
                                              facing_error_deg=20.0, by_speed=by_speed(0.25, 0.75))},
           "unguided": {"incontext_15f": {**_row(0.03, 1.0, 0.03, 64), "velocity_error": 2.4,
                                          "facing_error_deg": 90.0, "by_speed": by_speed(0.9, 3.9)}},
           "unsupported": {"dart": "classifier-based guidance is not supported"},
           "diverged": {"adaln_15f": "motion diverged in sequence 2 at segment 4"},
           "skipped": {}, "ground_truth": {**_row(0.005, 1.0, 0.018, 8), "velocity_error": None,
                                           "facing_error_deg": None}}
    return {"realism": realism, "impulses": impulses, "cbg": cbg}


def _csv(text: str) -> pd.DataFrame:
    return pd.read_csv(io.StringIO("\n".join(l for l in text.splitlines() if not l.startswith("# "))))


def test_all_three_tables_render_with_paper_gt_and_caption(tmp_path):
    paths = render_tables(metric_files(), tmp_path, data=DATA, profile="cpu")
    assert set(paths) == {"realism", "impulses", "cbg"}
    for protocol, name in (("realism", "table1_realism"), ("impulses", "table2_impulses"), ("cbg", "cbg_control")):
        for ext in ("md", "csv", "tex"):
            p = tmp_path / f"{name}.{ext}"
            text = p.read_text()
            assert GT_LABEL in text, (name, ext)
            # caption: profile, data, checkpoint, sampler steps; the not-a-reproduction note
            assert "Profile: cpu" in text and ("not AMASS" in text) and "NOT a reproduction" in text, (name, ext)
            assert "model.ckpt" in text.replace("\\_", "_") and "denoising steps per segment" in text, (name, ext)
            assert "NRDF" in text, (name, ext)
        assert (tmp_path / "figures" / f"{name}_bars.png").stat().st_size > 0
    md = (tmp_path / "table1_realism.md").read_text()
    assert f"> **{NOT_PAPER}**" in md
    assert "| ASR ↓ | ASR (paper) | ANCR ↑ | ANCR (paper) |" in md
    assert "| InContext | 0.031 | 0.024 | 1.000 | 1.000 | 12.300 | 0.074 |" in md  # ARD x1e-3
    assert "HumanEva 16, SFU 30 of 32 asked (only 30 chunks exist)" in md
    assert "sequences with a NaN/inf metric (left out of that metric's mean): AdaLN 2" in md
    assert "DiP-style (not evaluated)" in md and "CLoSD (off-the-shelf) (paper only)" in md

    t1 = _csv((tmp_path / "table1_realism.csv").read_text())
    row = t1.set_index("Model").loc["InContext"]
    assert row["ASR ↓"] == pytest.approx(0.031) and row["ASR (paper)"] == pytest.approx(0.024)
    assert gt_label(DATA) == "Ground truth (synthetic test chunks)" and "real test" not in md
    gt = t1.set_index("Model").loc[gt_label(DATA)]
    assert gt["ASR ↓"] == pytest.approx(0.006) and pd.isna(gt["ASR (paper)"])
    t2 = _csv((tmp_path / "table2_impulses.csv").read_text()).set_index("Model")
    paper = PAPER_NUMBERS["impulses"]
    assert t2.loc["InContext-8f", "ASR (paper)"] == pytest.approx(paper["incontext_8f"]["asr"])
    assert t2.loc["DART-style", "BPR % (paper)"] == pytest.approx(21.29)
    assert t2.loc["DART-style", "ANCR (paper)"] == pytest.approx(0.961)

    cbg = _csv((tmp_path / "cbg_control.csv").read_text())
    assert list(cbg["Guidance"][:2]) == ["CBG", "none"]
    assert cbg.loc[0, "Vel. err. @1 m/s ↓"] == pytest.approx(0.25) and cbg.loc[1, "Vel. err. @4 m/s ↓"] == pytest.approx(3.9)
    assert cbg.loc[0, "Paper"] == "n/a (Sup. Mat.)"
    assert cbg.set_index("Model").loc["DART-style", "Guidance"] == "not supported"
    wild = cbg.set_index("Model").loc["AdaLN"]
    assert wild["Guidance"] == "CBG: diverged" and pd.isna(wild["Vel. err. (all) ↓"])
    assert "ran away and were stopped" in (tmp_path / "cbg_control.md").read_text()
    g = cbg[cbg["Model"] == gt_label(DATA)].iloc[0]
    assert pd.isna(g["Vel. err. (all) ↓"]) and g["ASR ↓"] == pytest.approx(0.005)

    tex = (tmp_path / "table1_realism.tex").read_text()
    assert "\\begin{tabular}" in tex and "\\caption{" in tex and "\\label{tab:table1_realism}" in tex
    assert "incontext\\_15f" in tex and "$\\downarrow$" in tex


def test_amass_data_has_no_warning_and_paper_profile_no_profile_note():
    m = metric_files()["realism"]
    t = build_table("realism", {**m, "profile": "paper"}, data="AMASS", profile="paper")
    assert t.rows[-1][0] == "Ground truth (real test chunks)"  # real data only
    assert NOT_PAPER not in t.notes and not any("Profile `" in n for n in t.notes)
    assert "data: AMASS" in t.caption


def test_tables_stage_reads_metric_files(tmp_path):
    for protocol, m in {**metric_files(), "action": action_metrics(), "target": target_metrics()}.items():
        (tmp_path / "eval" / protocol).mkdir(parents=True)
        (tmp_path / "eval" / protocol / "metrics.json").write_text(json.dumps(m))
    (tmp_path / "data_report.json").write_text(json.dumps({"data": DATA}))
    (tmp_path / "models" / "incontext_15f").mkdir(parents=True)  # a cpu-profile training config
    cfg = {"model": {"kind": "incontext", "d_model": 128, "depth": 4, "heads": 4, "ff": 512},
           "data": {"horizon": 15}, "train": {"max_steps": 1500, "batch_size": 64, "lr": 1e-3, "ema_decay": 0.99,
                                               "normalize": True, "self_seed": {"prob": 0.0}},
           "body": {"kind": "mannequin", "num_betas": 16}}
    (tmp_path / "models" / "incontext_15f" / "config.yaml").write_text(json.dumps(cfg))
    adaptor = tmp_path / "adapt" / "controlnet_action"  # a cpu-profile adaptation config
    adaptor.mkdir(parents=True)
    (adaptor / "config.yaml").write_text(json.dumps({"adapt": {"lr": 1e-3, "batch_size": 16, "max_steps": 500,
                                                               "ema_decay": 0.99}, "body": cfg["body"]}))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MLFLOW_DISABLE_TELEMETRY": "true"}
    cmd = [sys.executable, str(ROOT / "pipelines/tables.py"), "profile=cpu", f"eval.out_dir={tmp_path}/eval",
           f"eval.model_dir={tmp_path}/models",
           f"eval.tables.out_dir={tmp_path}/tables", f"eval.data_report={tmp_path}/data_report.json",
           f"eval.action.adaptor_dir={tmp_path}/adapt", f"eval.target.adaptor_dir={tmp_path}/adapt",
           "tracking.enabled=false", f"hydra.run.dir={tmp_path}/hydra"]
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    for name in ("table1_realism", "table2_impulses", "cbg_control", "table3_action", "target_reaching"):
        for ext in ("md", "csv", "tex"):
            assert (tmp_path / "tables" / f"{name}.{ext}").stat().st_size > 0
    assert "Motion realism" in out.stdout
    md = (tmp_path / "tables" / "table1_realism.md").read_text()
    assert "training steps 1500 (paper 1000000)" in md and "lr 0.001 (paper 0.0001)" in md
    assert "standardised states True (paper False)" in md and "width 128 (paper 256)" in md
    tab3 = (tmp_path / "tables" / "table3_action.md").read_text()  # the base model's departures reach Tab. 3 too
    assert "Few-shot action adaptation" in tab3 and "base training steps 1500 (paper 1000000)" in tab3
    assert "adaptation lr 0.001 (paper 0.0001)" in tab3 and "adaptation steps 500 (paper 16000)" in tab3
    assert tab3.count("betas drawn as 16") == 1
    assert (tmp_path / "tables" / "figures" / "target_reaching_bars.png").stat().st_size > 0


def test_setting_deviations_list_every_difference_once():
    paper = {"train": {"max_steps": 1000000, "lr": 1e-4, "normalize": False}, "body": {"kind": "smplx", "num_betas": 16},
             "model": {"history": 20, "future": 40}}
    ours = {"train": {"max_steps": 1500, "lr": 1e-4, "normalize": True}, "body": {"kind": "mannequin", "num_betas": 16},
            "model": {"history": 10, "future": 40}}
    dev = setting_deviations(ours, paper)
    assert dev[:3] == ["training steps 1500 (paper 1000000)", "standardised states True (paper False)",
                       "history frames 10 (paper 20)"]
    assert "body model mannequin (paper smplx)" in dev and any("first 10" in d for d in dev)
    assert not any(d.startswith("lr") for d in dev)
    older = {**ours, "train": {k: v for k, v in ours["train"].items() if k != "normalize"}}  # predates the key
    assert not any("standardised" in d for d in setting_deviations(older, paper))
    text = deviations_text({"incontext_15f": dev[:2], "dip": dev})
    assert text.startswith("departures from the paper's training setting: training steps 1500")
    assert "DiP-style: history frames 10 (paper 20)" in text and text.count("training steps") == 1


def test_a_pipe_in_a_header_or_cell_does_not_split_the_markdown_column():
    md = Table("t", "T", ["P(a | b)", "x"], [["1 | 2", 0.5]], ["", ".1f"], "caption", []).to_markdown()
    header, rule, row = md.splitlines()[2:5]
    assert header == "| P(a \\| b) | x |" and row == "| 1 \\| 2 | 0.5 |"
    assert header.replace("\\|", "").count("|") == rule.count("|") == row.replace("\\|", "").count("|") == 3
