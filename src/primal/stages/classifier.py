"""Stage ``classifier``: train the R-precision action classifier (docs/adaptation.md#r-precision).

Reads the labelled store's train split (written by stage ``prepare_actions``: each sequence's
subset is its label), trains on overlapping canonical windows, and scores top-1 accuracy on the
test clips cut into non-overlapping ``test_chunk_frames``-frame chunks (a clip shorter than a chunk
counts as one chunk of its whole length cut to a multiple of the window; shorter than the window:
skipped). Outputs: ``<out_dir>/classifier.pt`` (primal.eval.action_classifier), ``config.yaml``;
``<report_dir>/metrics.json`` and ``confusion.png``.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from primal.io_utils import atomic_path, write_json
from primal.stages.common import save_config, tracked
from primal.stages.training import settings_of


@dataclass(frozen=True)
class ClassifierSettings:
    """``conf/classifier``, one field per key (the defaults are the YAML's; profiles set the sizes)."""

    store_dir: str              # the labelled store (train/, test/; subset = label)
    data_report: str            # its data report (the ``synthetic`` flag), if present
    window: int                 # frames per canonical window
    stride: int                 # between training windows (overlapping)
    steps: int
    batch_size: int
    lr: float
    weight_decay: float
    dropout: float
    mirror: bool                # left-right mirror augmentation (p = 0.5)
    d_model: int
    depth: int
    heads: int
    ff: int
    test_chunk_frames: int      # test clips are cut into non-overlapping chunks of this many frames
    out_dir: str
    report_dir: str

    # the settings primal.eval.action_classifier.train_classifier takes, by the same names
    TRAINING = ("window", "stride", "steps", "batch_size", "lr", "d_model", "depth", "heads", "ff", "dropout",
                "mirror", "weight_decay")

    @classmethod
    def from_cfg(cls, cfg: DictConfig) -> ClassifierSettings:
        return settings_of(cls, cfg.classifier)

    def training(self) -> dict:
        """``train_classifier``'s keyword arguments."""
        return {k: getattr(self, k) for k in self.TRAINING}


def open_split(store_dir: Path, split: str):
    """A split of the labelled store, or a clear error naming the stage that writes it."""
    from primal.data.store import MotionStore

    if not (store_dir / split / "meta.json").is_file():
        raise SystemExit(f"{store_dir / split}: labelled store not found; prepare the labelled data first "
                         f"(run `dvc repro prepare_actions` or python pipelines/prepare_actions.py)")
    return MotionStore(store_dir / split)


def train_clips(store, window: int) -> tuple[list[np.ndarray], list[str], list[str]]:
    """(joints of every train clip at least a window long, their labels, notes on skipped clips)."""
    clips, labels, notes = [], [], []
    for i in range(len(store)):
        seq = store.sequence(i)
        if len(seq["joints"]) < window:
            notes.append(f"train clip {seq['name']} ({len(seq['joints'])} frames) is shorter than the window: skipped")
            continue
        clips.append(seq["joints"])
        labels.append(seq["subset"])
    return clips, labels, notes


def test_chunks(store, chunk: int, window: int) -> tuple[list[np.ndarray], list[str], list[str]]:
    """Non-overlapping chunks of every test clip (see the module docstring), their labels, notes."""
    chunks, labels, notes = [], [], []
    for i in range(len(store)):
        seq = store.sequence(i)
        j, n = seq["joints"], len(seq["joints"])
        if n >= chunk:
            parts = [j[s:s + chunk] for s in range(0, n - chunk + 1, chunk)]
        elif n >= window:
            parts = [j[: n // window * window]]
            notes.append(f"test clip {seq['name']} ({n} frames) is shorter than a chunk: one chunk of "
                         f"{n // window * window} frames")
        else:
            parts = []
            notes.append(f"test clip {seq['name']} ({n} frames) is shorter than the window: skipped")
        chunks += parts
        labels += [seq["subset"]] * len(parts)
    return chunks, labels, notes



def synthetic_flag(path: Path) -> bool | None:
    """The data report's ``synthetic`` flag, or None when there is no report."""
    try:
        return json.loads(path.read_text()).get("synthetic")
    except (OSError, ValueError):
        return None


def plot_confusion(confusion: np.ndarray, labels: list[str], path: Path, title: str) -> None:
    """The confusion matrix (rows: true labels, shaded by their share) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(1.0 + 0.8 * len(labels), 0.8 + 0.8 * len(labels)))
    rows = confusion / np.maximum(confusion.sum(1, keepdims=True), 1)
    ax.imshow(rows, cmap="Blues", vmin=0.0, vmax=1.0)
    for (r, c), n in np.ndenumerate(confusion):
        ax.text(c, r, str(n), ha="center", va="center", color="white" if rows[r, c] > 0.5 else "black")
    ax.set_xticks(range(len(labels)), labels, rotation=45, ha="right")
    ax.set_yticks(range(len(labels)), labels)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def evaluate(clf, chunks: list[np.ndarray], chunk_labels: list[str], labels: list[str]) -> dict:
    """Top-1 accuracy (overall and per label), chunk counts and the confusion matrix."""
    from primal.eval.action_classifier import predict_probs

    truth = np.array([labels.index(s) for s in chunk_labels])
    pred = predict_probs(clf, chunks).argmax(-1).numpy()
    confusion = np.zeros((len(labels), len(labels)), np.int64)
    np.add.at(confusion, (truth, pred), 1)
    per_label = {lab: float(confusion[k, k] / confusion[k].sum()) if confusion[k].sum() else None
                 for k, lab in enumerate(labels)}
    return {"top1": float((pred == truth).mean()), "top1_per_label": per_label,
            "test_chunks_per_label": {lab: int(confusion[k].sum()) for k, lab in enumerate(labels)},
            "confusion": confusion.tolist()}


def run(cfg: DictConfig, root: Path) -> float:
    """Train and score the classifier; write its outputs; return the test top-1 accuracy."""
    from primal.eval.action_classifier import save_classifier, train_classifier

    c = ClassifierSettings.from_cfg(cfg)
    store_dir, out_dir, report_dir = root / c.store_dir, root / c.out_dir, root / c.report_dir
    train_store, test_store = open_split(store_dir, "train"), open_split(store_dir, "test")
    with tracked(cfg, "classifier") as run:
        clips, clip_labels, notes = train_clips(train_store, c.window)
        labels = sorted(set(train_store.meta["subsets"]) | set(test_store.meta["subsets"]))
        t0 = time.perf_counter()
        clf, history = train_classifier(clips, [labels.index(s) for s in clip_labels], len(labels), seed=cfg.seed,
                                        progress=True, **c.training())
        seconds = time.perf_counter() - t0
        chunks, chunk_labels, test_notes = test_chunks(test_store, c.test_chunk_frames, c.window)
        if not chunks:
            raise SystemExit(f"{store_dir / 'test'}: no test clip of at least {c.window} frames to score")
        metrics = {**evaluate(clf, chunks, chunk_labels, labels), "train_accuracy": history["train_accuracy"],
                   "train_windows": history["windows"], "final_loss": float(np.mean(history["loss"][-10:])),
                   "steps": int(c.steps), "train_seconds": seconds, "labels": labels,
                   "synthetic": synthetic_flag(root / c.data_report), "profile": cfg.profile_name,
                   "store_dir": str(c.store_dir), "notes": notes + test_notes}
        with atomic_path(out_dir) as tmp:
            tmp.mkdir()
            save_classifier(tmp / "classifier.pt", clf, labels,
                            config=OmegaConf.to_container(cfg.classifier, resolve=True),
                            metrics={k: metrics[k] for k in ("top1", "top1_per_label", "train_accuracy", "steps")})
            save_config(cfg, tmp / "config.yaml")
        write_json(report_dir / "metrics.json", metrics)
        plot_confusion(np.array(metrics["confusion"]), labels, report_dir / "confusion.png",
                       f"R-precision classifier, test chunks ({cfg.profile_name}): top-1 {metrics['top1']:.3f}")
        run.log_metrics({"top1": metrics["top1"], "train_accuracy": metrics["train_accuracy"],
                         "train_seconds": seconds})
        run.set_tags({"classifier": str(out_dir / "classifier.pt")})
        per = ", ".join(f"{k} {v:.2f}" if v is not None else f"{k} -" for k, v in metrics["top1_per_label"].items())
        print(f"classifier: {c.steps} steps in {seconds:.1f} s (train accuracy {metrics['train_accuracy']:.3f}); "
              f"test top-1 {metrics['top1']:.3f} on {len(chunks)} chunks ({per}); wrote {out_dir / 'classifier.pt'}")
        return metrics["top1"]
