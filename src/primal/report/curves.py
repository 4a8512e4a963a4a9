"""Loss curves from Lightning's CSV log: a tidy CSV for `dvc plots` and a PNG (offline-safe)."""
from __future__ import annotations

from pathlib import Path

import pandas as pd

from primal.io_utils import atomic_path


def plot_loss_curve(log_csvs: list[Path], out_csv: str | Path, out_png: str | Path, title: str = "") -> pd.DataFrame:
    """Merge Lightning ``metrics.csv`` logs (one per resumed run; later runs win), write a CSV and a PNG.
    With no log rows (a resumed run with no step left whose logs were deleted) the existing curve is
    kept; without one either, a one-line ValueError says so."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    logs = [pd.read_csv(p) for p in log_csvs if Path(p).stat().st_size > 0]
    if not any(len(d) for d in logs):
        if Path(out_csv).is_file() and Path(out_png).is_file():
            return pd.read_csv(out_csv)
        raise ValueError(f"{out_csv}: no training log to plot (no metrics.csv rows, no earlier curve); "
                         "delete the run's checkpoints to train it afresh")
    df = pd.concat(logs, ignore_index=True)
    cols = [c for c in ("train/loss", "train/simple", "train/fk", "train/fkv") if c in df.columns]
    curve = df.dropna(subset=cols[:1])[["step", *cols]].rename(columns=lambda c: c.replace("train/", ""))
    curve = curve.groupby("step", as_index=False).last()
    with atomic_path(out_csv) as tmp:
        curve.to_csv(tmp, index=False)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for c in curve.columns[1:]:
        ax.plot(curve["step"], curve[c], label=c)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("loss")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return curve
