"""The fidelity diagnostic (primal.diagnostics.fidelity and its rows, rollouts, restarts and tables) on fakes."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

import primal.diagnostics.fidelity as fidelity
import primal.diagnostics.fidelity_tables as tables
from fakes import FakeRollout, diagnostics_config, diagnostics_workspace
from primal.body.models import MannequinBody
from primal.data.store import MotionStore, SequenceRecord, write_split
from primal.diagnostics.context import make_context
from primal.diagnostics.measures import MOVING_SPEED, SPEED_TOLERANCE
from primal.diagnostics.fidelity_tables import pace_table
from primal.diagnostics.paces import keeps_pace, steady_moments
from primal.diagnostics.restarts import restarts, still_seeds
from primal.diagnostics.rollouts import rollout, spread, teacher_forced
from primal.diagnostics.rows import public, seeds_real, settings


# the training-recipe rows, as diagnostics/dvc.yaml's stage fidelity_recipes asks for them
RECIPES = "diagnostics.fidelity.compare_models=[incontext_15f_release,incontext_15f_fk_unscaled,incontext_15f_cosine]"


def touch(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"not a checkpoint: the generator is faked")
    return path


def test_rows_one_cause_each_in_table_order(tmp_path):
    f = diagnostics_config(RECIPES).diagnostics.fidelity
    for step in (2, 4, 6):
        touch(tmp_path / "models" / "incontext_15f" / "steps" / f"step={step}.ckpt")
    rows = settings(f, tmp_path / "models")
    assert [r["group"] for r in rows][:4] == ["pipeline", "training recipe", "training recipe", "training recipe"]
    assert rows[0]["setting"] == "incontext_15f (K=5, noise x1.25 on steps t >= 40)"   # conf/sampler/free_motion.yaml
    hot = [r for r in rows if r["group"] == "temperature"]
    assert [r["setting"] for r in hot] == ["noise x2 on steps t >= 25"]   # the smoke profile's temperature row
    assert all(r["sampler"] == rows[0]["sampler"] == {"temperature": 1.25, "temperature_from_t": 40}
               for r in rows if r not in hot)   # one change against the pipeline's row: it samples as that one
    budget = [r["setting"] for r in rows if r["group"] == "training budget"]
    assert budget == ["incontext_15f after 2 steps", "incontext_15f after 4 steps", "raw weights (no EMA)"]
    assert [r["setting"] for r in rows if r["group"] == "sampler"] == ["K=2", "K=2, linspace spacing"]
    assert [r["overrides"] for r in rows if r["group"] == "post-processing"] == [
        {"reproject": False}, {"snap": False}, {"inertialize": False}, {"inertial_velocity": True}]
    assert rows[-1]["teacher"] and rows[-2]["overrides"] == {"seed_velocity": "fk"}
    seeded = [r["setting"] for r in rows if seeds_real(r)]
    assert seeded == [rows[0]["setting"], *f.compare_models, "noise x2 on steps t >= 25"]
    assert public(rows[1], tmp_path)["checkpoint"] == "models/incontext_15f_release/model.ckpt"


def test_rows_chooses_the_causes_after_the_pipeline_row(tmp_path):
    for step in (2, 4):   # the last is the evaluated model itself
        touch(tmp_path / "models" / "incontext_15f" / "steps" / f"step={step}.ckpt")
    dag = settings(diagnostics_config("diagnostics.fidelity.rows=[training_budget,temperature]").diagnostics.fidelity,
                   tmp_path / "models")   # the default DAG's stage fidelity
    assert [(r["group"], r["setting"]) for r in dag] == [
        ("pipeline", "incontext_15f (K=5, noise x1.25 on steps t >= 40)"), ("training budget", "incontext_15f after 2 steps"),
        ("training budget", "raw weights (no EMA)"), ("temperature", "noise x2 on steps t >= 25")]
    causes = settings(diagnostics_config("diagnostics.fidelity.rows=[sampler_steps,spacing,post_processing,"
                                         "seed_velocity,exposure]").diagnostics.fidelity, tmp_path / "models")
    every = settings(diagnostics_config().diagnostics.fidelity, tmp_path / "models")
    assert [r["setting"] for r in dag] + [r["setting"] for r in causes[1:]] == [
        r["setting"] for r in sorted(every, key=lambda r: r["group"] not in ("pipeline", "training budget",
                                                                              "temperature"))]
    # the two stages split the rows, none twice
    with pytest.raises(ValueError, match=r"unknown \['post-processing'\]"):
        settings(diagnostics_config("diagnostics.fidelity.rows=[post-processing]").diagnostics.fidelity, tmp_path)


def test_rollouts_free_running_teacher_forced_and_spread(tmp_path):
    ws = diagnostics_workspace(tmp_path)
    ctx = make_context(diagnostics_config(), ws, {"SFU": 3}, 45)
    gen = FakeRollout(speed=1.0)
    joints, breaks, sp, per = rollout(gen, {"teacher": False}, ctx.states, ctx.betas, 40, 0, batch=2)
    assert joints.shape == (3, 40, 22, 3) and breaks == () and per == 14 and sp == 0.0
    assert [c for c in gen.calls if c[1] == 40] == [(2, 40), (1, 40)]  # in batches
    forced = teacher_forced(gen, ctx.states, ctx.betas, 40, torch.Generator().manual_seed(0))
    assert forced.shape == (3, 40, 22, 3)  # segments of 14, 14 and 12 frames, each from the real frames
    _, breaks, _, _ = rollout(gen, {"teacher": True}, ctx.states, ctx.betas, 40, 0, batch=2)
    assert list(breaks) == [0, 14, 28]
    assert spread(FakeRollout(noise=0.5), ctx.states, ctx.betas, 0) > 0.1  # the draws differ: the noise is heard


def one_sequence_test_split(tmp_path, transl: np.ndarray):
    """A test split of one rest-pose sequence moving by ``transl`` (T, 3), and the diagnostics' metric config."""
    pose = np.zeros((len(transl), 22, 3), np.float32)
    with torch.no_grad():
        joints = MannequinBody().joints(torch.zeros(16), torch.from_numpy(transl), torch.from_numpy(pose[:, 0]),
                                        torch.from_numpy(pose[:, 1:])).numpy()
    write_split(tmp_path / "test", [SequenceRecord("S/one", "SFU", transl, pose, joints, np.zeros(16, np.float32), 30.0)])
    return MotionStore(tmp_path / "test"), make_context(diagnostics_config(), diagnostics_workspace(tmp_path / "ws")).metric_cfg


def test_restarts_from_the_still_moments_of_the_data(tmp_path):
    test, cfg = one_sequence_test_split(tmp_path, np.tile(np.array([[0.0, 0.95, 0.0]], np.float32), (80, 1)))  # still
    still = still_seeds(test, [test.joints[:]], cfg, count=4, seed=0)
    assert len(still["frame"]) == 4 and still["summary"]["start"] == 0.0 and still["summary"]["found"] > 4
    moving = restarts(FakeRollout(speed=1.0), test, still, 10, cfg, 0)
    standing = restarts(FakeRollout(speed=0.0), test, still, 10, cfg, 0)
    assert moving["start"] == 1.0 and moving["median"] == pytest.approx(1.0, rel=1e-3) and standing["start"] == 0.0
    assert restarts(FakeRollout(), test, {"frame": np.zeros(0, int), "sequence": np.zeros(0, int)}, 10, cfg, 0)["seeds"] == 0


def test_paces_continue_the_steady_walks_of_the_data(tmp_path):
    x = np.arange(400, dtype=np.float32) / 30.0          # walking along +x at 1 m/s
    test, cfg = one_sequence_test_split(tmp_path, np.stack([x, np.full(400, 0.95, np.float32), np.zeros(400, np.float32)], 1))
    steady = steady_moments(test, [test.joints[:]], cfg, count=3, seed=0)
    assert len(steady["frame"]) == 3 and steady["summary"]["found"] >= 3
    assert steady["pace"] == pytest.approx(np.ones(3), rel=1e-3)      # the data keeps its 1 m/s
    assert steady["summary"]["last_window"] == pytest.approx(1.0, rel=1e-3) and steady["summary"]["runs_away"] == 0.0
    kept = keeps_pace(FakeRollout(speed=1.0), test, steady, 10, cfg, 0, 240)
    away = keeps_pace(FakeRollout(speed=2.5), test, steady, 10, cfg, 0, 240)
    assert kept["first_segment"] == pytest.approx(1.0, rel=1e-2) and (kept["keeps_moving"], kept["runs_away"]) == (1.0, 0.0)
    assert away["last_window"] == pytest.approx(2.5, rel=1e-2) and away["runs_away"] == 1.0
    table = pace_table([{"group": "pipeline", "setting": "m", "paces": away}], steady["summary"], "smoke", "data", 240)
    assert [r[2] for r in table.rows] == ["all", "0.3-0.8", "0.8-1.2", ">= 1.2"] * 2   # all, then per walker's pace
    assert table.rows[4][-1] == 1.0 and table.rows[6][3] == 3 and table.rows[5][3] == 0 and table.rows[5][4] is None
    assert [b["moments"] for b in away["by_pace"]] == [0, 3, 0] and "in turn from each pace: 0.3-0.8" in table.caption
    short = steady_moments(test, [test.joints[:200]], cfg, count=3, seed=0)  # 6.7 s: no moment has 8 s after it
    assert short["frame"].size == 0 and short["summary"]["moments"] == 0 and short["summary"]["runs_away"] is None
    assert keeps_pace(FakeRollout(), test, short, 10, cfg, 0, 240)["moments"] == 0
    assert "0 moments" in pace_table([], short["summary"], "smoke", "data", 240).caption


def test_captions_state_the_thresholds_of_their_constants(monkeypatch):
    ref = {k: 1.0 for k in ("speed_0_2s", "speed_6_8s", "stopped", "peak_speed_max", "turn_rate", "turn_bias", "asr",
                            "ancr", "jitter_pelvis", "jitter_feet")}
    caption = tables.fidelity_table([], ref, "smoke", "data", 2, 45, 0).caption
    assert f"within {SPEED_TOLERANCE * 100:g} % of the data's" in caption and "max(2x the data's, 0.05)" in caption
    assert "slower than 0.2 m/s over seconds 6-8" in caption and "over 8 noise draws" in caption
    monkeypatch.setattr(tables, "SPEED_TOLERANCE", 0.3)
    monkeypatch.setattr(tables, "STOPPED_SPEED", 0.1)
    caption = tables.fidelity_table([], ref, "smoke", "data", 2, 45, 3).caption
    assert "within 30 % of the data's" in caption and "slower than 0.1 m/s" in caption and "seed 3)" in caption
    rates = {"start": 0.1, "stop": 0.2, "moving_share": 0.3}
    still = {"seeds": 4, "found": 9, "start": 0.5, "median": 0.2, "p90": 0.4}
    text = tables.transitions_table([], rates, still, "smoke", "data").caption
    assert f"Windows of 14 frames (one segment) stand when their mean pelvis speed is below {MOVING_SPEED} m/s" in text
    monkeypatch.setattr(tables, "SEGMENT_FRAMES", 10)
    assert "Windows of 10 frames" in tables.transitions_table([], rates, still, "smoke", "data").caption


def test_fidelity_writes_every_row_and_no_real_seeds(tmp_path, monkeypatch):
    ws = diagnostics_workspace(tmp_path)
    touch(ws / "models" / "incontext_15f" / "model.ckpt")
    touch(ws / "models" / "incontext_15f_release" / "model.ckpt")
    used = []
    monkeypatch.setattr(fidelity, "generator",
                        lambda spec, device, runtime: used.append((spec["setting"], device, runtime)) or FakeRollout(0.8))
    fidelity.run(diagnostics_config("diagnostics.fidelity.num_frames=40", "eval.runtime=onnx", RECIPES), ws)
    out = ws / "reports" / "diagnostics" / "fidelity"
    assert {p.name for p in out.iterdir()} == {f"{t}.{e}" for t in ("fidelity", "skating", "transitions", "seed_paces", "paces")
                                              for e in ("md", "csv", "tex")} | {"fidelity.json", "speed.png", "seed_paces.png"}
    report = json.loads((out / "fidelity.json").read_text())
    assert "real_seeds" not in report and report["profile"] == "smoke" and report["states"] == 2
    missing = {r["setting"]: r["missing"] for r in report["rows"] if "missing" in r}
    assert missing == {n: f"models/{n}/model.ckpt not found" for n in ("incontext_15f_fk_unscaled", "incontext_15f_cosine")}
    assert len(used) == len(report["rows"]) - 2 and {d for _, d, _ in used} == {"cpu"}  # eval.device
    assert {r for _, _, r in used} == {"onnx"} and report["runtime"] == "onnx"  # eval.runtime, recorded
    assert "Profile: smoke; runtime: onnx;" in (out / "fidelity.md").read_text()
    assert "restarts" in report["rows"][0] and "paces" in report["rows"][0] and "steady_walks" in report
    assert all(r["seed_paces"]["all"]["seeds"] == 2 for r in report["rows"] if "missing" not in r)
    assert "| pipeline | incontext_15f (K=5, noise x1.25 on steps t >= 40) | all | 2 |" in (out / "seed_paces.md").read_text()
    assert report["rows"][0]["checkpoint"] == "models/incontext_15f/model.ckpt"
    text = (out / "fidelity.md").read_text()
    assert "NOT a reproduction" in text and "| pipeline | incontext_15f (K=5, noise x1.25 on steps t >= 40) |" in text


def test_steady_walks_are_picked_in_turn_from_each_pace(tmp_path):
    """Slow walks are rare among the steady ones: the pick takes one of each pace in turn until a pace runs out."""
    t = np.arange(1800)
    pace = np.select([t < 600, t < 1200], [0.5, 1.0], 1.6)                      # 20 s at 0.5, 1.0 and 1.6 m/s
    x = np.concatenate([[0.0], np.cumsum(pace[1:] / 30.0)])
    test, cfg = one_sequence_test_split(tmp_path, np.stack([x, np.full(1800, 0.95), np.zeros(1800)], 1).astype(np.float32))
    steady = steady_moments(test, [test.joints[:]], cfg, count=9, seed=0)
    assert sorted(np.round(steady["pace"], 1).tolist()) == [0.5] * 3 + [1.0] * 3 + [1.6] * 3
    assert [b["moments"] for b in steady["summary"]["by_pace"]] == [3, 3, 3]
    assert steady_moments(test, [test.joints[:]], cfg, count=1000, seed=0)["frame"].size == steady["summary"]["found"]
