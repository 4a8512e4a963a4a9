"""Loss curves from Lightning's CSV log: a tidy CSV for `dvc plots` and a PNG (offline-safe)."""
from __future__ import annotations

from pathlib import Path

import pandas as pd

from primal.io_utils import atomic_path


def validation_curve(log_csvs: list[Path]) -> pd.DataFrame:
    """The held-out loss rows of the logs (primal.train.validation: ``heldin/*``, ``val/*``), one per
    step (later runs win); empty when the run logged none."""
    logs = [pd.read_csv(p) for p in log_csvs if Path(p).stat().st_size > 0]
    df = pd.concat(logs, ignore_index=True) if logs else pd.DataFrame()
    cols = sorted(c for c in df.columns if c.startswith(("heldin/", "val/")))
    if "val/loss" not in cols:
        return pd.DataFrame()
    curve = df.dropna(subset=["val/loss"])[["step", *cols]]
    return curve.groupby("step", as_index=False).last()


def plot_loss_curve(log_csvs: list[Path], out_csv: str | Path, out_png: str | Path, title: str = "",
                    validation_csv: str | Path | None = None) -> pd.DataFrame:
    """Merge Lightning ``metrics.csv`` logs (one per resumed run; later runs win), write a CSV and a PNG.
    With no log rows (a resumed run with no step left whose logs were deleted) the existing curve is
    kept; without one either, a one-line ValueError says so. With ``validation_csv`` and held-out
    losses in the logs, also that CSV and a second panel: held-in vs held-out loss per noise level."""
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
    held_out = validation_curve(log_csvs) if validation_csv is not None else pd.DataFrame()
    if len(held_out):
        with atomic_path(validation_csv) as tmp:
            held_out.to_csv(tmp, index=False)
    fig, axes = plt.subplots(1, 2 if len(held_out) else 1, figsize=(12 if len(held_out) else 6, 3.5), squeeze=False)
    ax = axes[0, 0]
    for c in curve.columns[1:]:
        ax.plot(curve["step"], curve[c], label=c)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("loss")
    ax.set_title(title)
    ax.legend()
    if len(held_out):
        plot_held_out(axes[0, 1], held_out)
    fig.tight_layout()
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return curve


def plot_held_out(ax, curve: pd.DataFrame) -> None:
    """Held-in (dashed) vs held-out (solid) loss per noise-level bucket, one colour per bucket."""
    buckets = [c.split("_", 1)[1] for c in curve.columns if c.startswith("val/loss_")]
    for i, b in enumerate(["all", *buckets]):
        suffix = "" if b == "all" else f"_{b}"
        colour = f"C{i}"
        ax.plot(curve["step"], curve[f"val/loss{suffix}"], color=colour, label=f"val {b}", lw=2 if b == "all" else 1)
        if f"heldin/loss{suffix}" in curve:
            ax.plot(curve["step"], curve[f"heldin/loss{suffix}"], color=colour, ls="--", lw=2 if b == "all" else 1)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("loss (eval mode, fixed noise)")
    ax.set_title("held-out sequences (solid) vs training windows (dashed)")
    ax.legend(fontsize=7)
