"""The held-out loss curve (primal.train.validation): logged per noise-level bucket next to the
training loss, reported at the end, and without any effect on the weights a run trains."""
import json

import pandas as pd
import pytest
import torch

from fakes import smoke_checkpoint
from primal.train.validation import ValidationSettings, bucket_edges

def test_buckets_are_fractions_of_t_and_bad_settings_are_refused():
    assert bucket_edges([0.0, 0.2, 0.5, 1.0], 50) == [(0, 10), (10, 25), (25, 50)]
    assert bucket_edges([0.0, 0.2, 0.5, 1.0], 4) == [(0, 1), (1, 2), (2, 4)]
    with pytest.raises(ValueError, match="rise from 0 to 1"):
        ValidationSettings(every=1, windows=4, buckets=[0.0, 0.5], batch_size=2)
    with pytest.raises(ValueError, match="every >= 0"):
        ValidationSettings(every=-1, windows=4, buckets=[0.0, 1.0], batch_size=2)


@pytest.mark.slow  # two smoke pretrainings in subprocesses
def test_validation_curve_is_logged_reported_and_leaves_training_unchanged(tmp_path):
    from fakes import fake_workspace

    ws = fake_workspace(tmp_path)
    with_val = smoke_checkpoint(ws, "val", 6, "train.validation.every=3")
    without = smoke_checkpoint(ws, "noval", 6, "train.validation.every=0")
    a = torch.load(with_val, map_location="cpu", weights_only=True)["state_dict"]
    b = torch.load(without, map_location="cpu", weights_only=True)["state_dict"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert (ws / "val/report/loss.csv").read_bytes() == (ws / "noval/report/loss.csv").read_bytes()

    curve = pd.read_csv(ws / "val/report/validation.csv")
    assert list(curve["step"]) == [3, 6]
    for s in ("heldin", "val"):
        assert {f"{s}/loss", f"{s}/loss_t0-10", f"{s}/loss_t10-25", f"{s}/loss_t25-50"} <= set(curve.columns)
    assert (curve["val/loss"] > 0).all()
    m = json.loads((ws / "val/report/metrics.json").read_text())["validation"]
    assert m["step"] == 6 and m["val/gap"] == pytest.approx(m["val/loss"] / m["heldin/loss"] - 1)
    assert m["best_val_step"] in (3, 6) and "test split" in m["held_out"]
    assert "validation" not in json.loads((ws / "noval/report/metrics.json").read_text())
    assert not (ws / "noval/report/validation.csv").exists()
