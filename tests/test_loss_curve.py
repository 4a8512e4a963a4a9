"""The training loss curve (primal.report.curves.plot_loss_curve) from Lightning's CSV logs."""
from __future__ import annotations

import pandas as pd
import pytest

from primal.report.curves import plot_loss_curve


def _log(path, steps, loss):
    path.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame({"epoch": 0, "step": steps, "train/loss": loss, "train/simple": loss}).to_csv(path, index=False)
    return path


def test_resumed_logs_merge_with_the_later_run_winning(tmp_path):
    a = _log(tmp_path / "log/version_0/metrics.csv", [10, 20], [1.0, 0.8])
    b = _log(tmp_path / "log/version_1/metrics.csv", [20, 30], [0.7, 0.5])
    curve = plot_loss_curve([a, b], tmp_path / "loss.csv", tmp_path / "loss.png")
    assert curve["step"].tolist() == [10, 20, 30] and curve["loss"].tolist() == [1.0, 0.7, 0.5]
    assert (tmp_path / "loss.png").stat().st_size > 0


def test_no_log_keeps_the_earlier_curve_or_says_why_it_cannot_plot(tmp_path):
    with pytest.raises(ValueError, match="loss.csv: no training log to plot"):
        plot_loss_curve([], tmp_path / "loss.csv", tmp_path / "loss.png")
    assert not (tmp_path / "loss.csv").exists()
    plot_loss_curve([_log(tmp_path / "log/version_0/metrics.csv", [10], [1.0])], tmp_path / "loss.csv",
                    tmp_path / "loss.png")
    empty = tmp_path / "log/version_1/metrics.csv"
    empty.parent.mkdir()
    empty.write_text("")
    kept = plot_loss_curve([empty], tmp_path / "loss.csv", tmp_path / "loss.png")  # a resume with no step left
    assert kept["step"].tolist() == [10]
