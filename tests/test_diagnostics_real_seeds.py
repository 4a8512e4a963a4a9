"""Continuations of real clips (primal.diagnostics.real_seeds, pipelines/real_seeds.py) on fakes."""
from __future__ import annotations

import json

import pytest

import primal.diagnostics.real_seeds as real_seeds
from fakes import FakeRollout, diagnostics_config, diagnostics_workspace, smooth_motion
from primal.body.models import MannequinBody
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
    monkeypatch.setattr(real_seeds, "generator", lambda spec, device: gens.append(FakeRollout(1.0)) or gens[-1])
    cfg = diagnostics_config(f"diagnostics.real_seeds.clips_dir={tmp_path / 'clips'}",
                             "diagnostics.real_seeds.clips=[walk.npz,missing.bvh]", "diagnostics.real_seeds.num_frames=240")
    real_seeds.run(cfg, ws)
    out = ws / "reports" / "diagnostics" / "real_seeds"
    assert {p.name for p in out.iterdir()} == {"real_seeds.md", "real_seeds.csv", "real_seeds.tex", "real_seeds.json",
                                              "manifest.json"}
    report = json.loads((out / "real_seeds.json").read_text())
    settings = ["incontext_15f as evaluated (K=5)", "noise x2 on steps t >= 25 (temperature)"]  # the recipes: missing
    assert [(r["clip"], r["setting"]) for r in report["rows"]] == [(c, s) for s in settings for c in ("walk.npz", "missing.bvh")]
    walk = report["rows"][0]
    assert walk["clip_frames"] == 120 and walk["clip_speed"] == pytest.approx(0.73 ** 0.5, rel=0.05)  # its own
    assert walk["speed_6_8s"] == pytest.approx(1.0) and walk["keeps_moving"]  # the fake walks on at 1 m/s
    assert len(walk["sweep_frames"]) == 8 and (walk["sweep_at_pace"], walk["sweep_runs_away"]) == (1.0, 0.0)
    assert "error" in report["rows"][1] and [s["setting"] for s in report["settings"]] == settings
    assert gens[0].calls[0] == (1, 240) and gens[0].calls[1] == (8, 240)  # the seed frame, then the sweep in one batch
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["clips"] == {"walk.npz": file_sha256(clip), "missing.bvh": None}
    assert manifest["checkpoints"] == {"models/incontext_15f/model.ckpt": file_sha256(ckpt)}
    caption = (out / "real_seeds.md").read_text()
    assert f"real clips from {tmp_path / 'clips'} (never trained on), seeded at their frame 10 (30 fps)" in caption
    assert "kept the clip's pace (0.5x-1.5x its speed) or ran away (above 2x)" in caption
