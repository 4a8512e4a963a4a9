"""Continuations of real clips (primal.diagnostics.real_seeds, pipelines/real_seeds.py) on fakes."""
from __future__ import annotations

import json

import numpy as np
import pytest

import primal.diagnostics.real_seeds as real_seeds
from fakes import FakeRollout, diagnostics_config, diagnostics_workspace, smooth_motion
from primal.body.models import MannequinBody
from primal.diagnostics.measures import steady_walks
from primal.eval.metrics import MetricConfig
from primal.io.export import write_amass_npz
from primal.io_utils import file_sha256


def fake_clip(path, frames: int = 120, seed: int = 7):
    transl, pose, betas = smooth_motion(frames, seed)
    return write_amass_npz(path, transl, pose, betas, MannequinBody())


def test_without_clips_it_says_why_in_one_line_and_writes_nothing(tmp_path, capsys):
    ws = diagnostics_workspace(tmp_path)
    real_seeds.run(diagnostics_config("diagnostics.real_seeds.clips_dir=no/such/clips"), ws)
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "no/such/clips" in out[0] and "not found" in out[0]
    assert not (ws / "reports" / "diagnostics").exists()


def test_real_seed_rows_table_and_manifest(tmp_path, monkeypatch):
    ws = diagnostics_workspace(tmp_path)
    clip = fake_clip(tmp_path / "clips" / "walk.npz")
    ckpt = ws / "models" / "incontext_15f" / "model.ckpt"
    ckpt.parent.mkdir(parents=True)
    ckpt.write_bytes(b"a checkpoint the faked generator never reads")
    gens = []
    monkeypatch.setattr(real_seeds, "generator", lambda spec, device, runtime: gens.append(FakeRollout(1.0)) or gens[-1])
    cfg = diagnostics_config(f"diagnostics.real_seeds.clips_dir={tmp_path / 'clips'}",
                             "diagnostics.real_seeds.clips=[walk.npz,missing.bvh]", "diagnostics.real_seeds.num_frames=240")
    real_seeds.run(cfg, ws)
    out = ws / "reports" / "diagnostics" / "real_seeds"
    assert {p.name for p in out.iterdir()} == {"real_seeds.md", "real_seeds.csv", "real_seeds.tex", "real_seeds.json",
                                              "real_seed_targets.md", "real_seed_targets.csv", "real_seed_targets.tex",
                                              "manifest.json"}
    report = json.loads((out / "real_seeds.json").read_text())
    settings = ["incontext_15f (K=5, noise x1.25 on steps t >= 40)", "noise x2 on steps t >= 25"]  # the recipes: missing
    assert [(r["clip"], r["setting"]) for r in report["rows"]] == [(c, s) for s in settings for c in ("walk.npz", "missing.bvh")]
    walk = report["rows"][0]
    assert walk["clip_frames"] == 120 and walk["clip_speed"] == pytest.approx(0.73 ** 0.5, rel=0.05)  # its own
    assert walk["speed_6_8s"] == pytest.approx(1.0) and walk["keeps_moving"]  # the fake walks on at 1 m/s
    assert len(walk["sweep_frames"]) == 8 and (walk["sweep_at_pace"], walk["sweep_runs_away"]) == (1.0, 0.0)
    assert "error" in report["rows"][1] and [s["setting"] for s in report["settings"]] == settings
    assert len(walk["sweep_speeds"]) == 32 and len(walk["sweep_jitter_ratios"]) == 32 and walk["clip_jitter_pelvis"] > 0
    targets = {t["setting"]: t for t in report["targets"]}   # the data's own row, then the walk's sweep per setting
    assert list(targets) == [real_seeds.DATA_SETTING, *settings] and targets[settings[0]]["clips"] == ["walk.npz"]
    t = targets[settings[0]]
    assert t["continuations"] == 32 and (t["moving"], t["runs_away"]) == (1.0, 0.0) and t["moving_ok"] and t["runs_away_ok"]
    assert t["jitter_ratio"] == pytest.approx(sorted(walk["sweep_jitter_ratios"])[16], rel=0.6)
    md = (out / "real_seed_targets.md").read_text()
    assert "Real walks continued from every seed frame: the targets" in md and "| pass |" in md
    assert gens[0].calls[0] == (1, 240) and gens[0].calls[1] == (32, 240)  # the seed frame, then 8 frames x 4 draws at once
    assert report["seed_draws"] == 4 and "8 seed frames spread over each clip, 4 noise draws from each" in md
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["clips"] == {"walk.npz": file_sha256(clip), "missing.bvh": None}
    assert manifest["checkpoints"] == {"models/incontext_15f/model.ckpt": file_sha256(ckpt)}
    caption = (out / "real_seeds.md").read_text()
    assert f"real clips from {tmp_path / 'clips'} (never trained on), seeded at their frame 10 (30 fps)" in caption
    assert "kept the clip's pace (0.5x-1.5x its speed) or ran away (above 2x)" in caption


def test_a_clip_shorter_than_the_models_history_is_an_error_row_naming_it(tmp_path):
    fake_clip(tmp_path / "short.npz", frames=30)
    fake_clip(tmp_path / "walk.npz")
    gen = FakeRollout(1.0)
    gen.required_frames = 32  # a model of history 31
    r = diagnostics_config("diagnostics.real_seeds.num_frames=60").diagnostics.real_seeds
    r.clips = ["short.npz", "walk.npz"]
    rows = real_seeds.real_seed_rows(r, tmp_path, MannequinBody(), gen, "history", MetricConfig(), 0,
                                     np.full(21, 180.0))
    assert "short.npz" in rows[0]["error"] and "needs frames" in rows[0]["error"]
    assert "error" not in rows[1] and len(rows[1]["sweep_speeds"]) == 32


def test_sweep_targets_pool_walking_clips_and_judge_each_target():
    def row(clip, speed, sweep, ratios, setting="m"):
        return {"clip": clip, "setting": setting, "clip_speed": speed, "sweep_speeds": sweep, "sweep_jitter_ratios": ratios}
    rows = [row("walk", 1.0, [0.6, 0.5, 0.1, 2.5], [1.0, 3.0, 1.5, 1.5]),
            row("fast", 2.0, [2.0, 2.0, 0.0, float("nan")], [1.0, 1.0, 1.0, 1.0]),
            row("stand", 0.1, [0.0, 0.0], [9.0, 9.0]),           # not a walk: left out
            {"clip": "broken", "setting": "m", "error": "unreadable"}]
    (t,) = real_seeds.sweep_targets(rows)
    assert t["clips"] == ["walk", "fast"] and t["continuations"] == 7
    assert t["moving"] == pytest.approx(5 / 7) and not t["moving_ok"]        # 0.6, 0.5, 2.5, 1.0, 1.0 of 7
    assert t["runs_away"] == pytest.approx(1 / 7) and not t["runs_away_ok"]   # 2.5x
    assert t["jitter_ratio"] == 1.0 and t["jitter_ok"]


def test_steady_walks_continue_only_steady_walks():
    fps = 30.0
    ratios = lambda v: np.asarray([m[2] for m in steady_walks(v, fps)])  # noqa: E731
    walk = np.full(int(10 * fps), 1.0)                     # 10 s at 1 m/s
    assert steady_walks(walk, fps) == [(60, 1.0, 1.0, 1.0)]  # the one moment with 8 s after it
    faster = np.concatenate([np.full(60, 1.0), np.full(300, 2.5)])       # a steady walk, then 2.5x
    assert ratios(faster)[0] == pytest.approx(2.5) and steady_walks(faster, fps)[0][3] == pytest.approx(2.5)
    start = np.concatenate([np.zeros(30), np.full(30, 1.0), np.full(300, 1.0)])  # standing, then off: not steady
    assert steady_walks(start, fps)[0][0] == 90                # only 2 s after it set off
    assert steady_walks(np.full(360, 0.1), fps) == []          # too slow to be a walk


def test_data_targets_judge_the_data_as_the_models():
    t = np.arange(310)[:, None, None] / 30.0   # 10.3 s
    walk = np.concatenate([t * np.array([1.0, 0.0, 0.0]), np.zeros((len(t), 1, 3))], axis=1)  # pelvis at 1 m/s
    row = real_seeds.data_targets([walk, walk * 0.0], MetricConfig())
    assert row["setting"] == real_seeds.DATA_SETTING and row["continuations"] == 1   # the standing one has no walk
    assert (row["moving"], row["runs_away"]) == (1.0, 0.0) and row["moving_ok"] and row["runs_away_ok"]
    assert row["jitter_ratio"] is None and row["jitter_ok"] is None


def test_it_follows_the_rows_the_committed_fidelity_study_measured(tmp_path, monkeypatch):
    ws = diagnostics_workspace(tmp_path)
    fake_clip(tmp_path / "clips" / "walk.npz")
    ckpt = ws / "models" / "long" / "model.ckpt"
    ckpt.parent.mkdir(parents=True)
    ckpt.write_bytes(b"a checkpoint the faked generator never reads")
    study = ws / "reports" / "diagnostics" / "fidelity" / "fidelity.json"
    study.parent.mkdir(parents=True)
    row = {"group": "pipeline", "setting": "long as evaluated (K=5)", "checkpoint": "models/long/model.ckpt",
           "num_steps": 5, "spacing": "trailing", "ema": True, "teacher_forcing": False, "overrides": {}}
    hot = {**row, "group": "temperature", "setting": "noise x1.5", "sampler": {"temperature": 1.5, "temperature_from_t": 3}}
    budget = {**row, "group": "training budget", "setting": "after 1 step"}  # does not seed from real clips
    study.write_text(json.dumps({"rows": [{**row, "sampler": {}}, hot, {**budget, "sampler": {}}]}))
    specs = []
    monkeypatch.setattr(real_seeds, "generator", lambda spec, device, runtime: specs.append(spec) or FakeRollout(1.0))
    real_seeds.run(diagnostics_config(f"diagnostics.real_seeds.clips_dir={tmp_path / 'clips'}",
                                      "diagnostics.real_seeds.clips=[walk.npz]"), ws)
    assert [(s["setting"], s["checkpoint"], s["sampler"]) for s in specs] == [
        ("long as evaluated (K=5)", ckpt, {}), ("noise x1.5", ckpt, hot["sampler"])]
    study.write_text("{}")
    with pytest.raises(ValueError, match=r"fidelity.json: not a fidelity report \(KeyError"):
        real_seeds.run(diagnostics_config(f"diagnostics.real_seeds.clips_dir={tmp_path / 'clips'}"), ws)
