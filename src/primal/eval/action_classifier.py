"""The R-precision action classifier (the paper's Tab. 3 metric; docs/adaptation.md#r-precision).

R-precision is the top-1 accuracy of an action classifier trained on the few-shot labelled data:
a small transformer over canonical motion windows, trained with cross-entropy; a sequence's
prediction is the mean softmax over its non-overlapping windows.

What the classifier sees: windows of ``window`` frames of the 22 world joints (Y-up), each
expressed in the frame of its own first frame (origin: that frame's pelvis x and z, the height
kept; rotated about +Y so that its facing, :func:`primal.eval.metrics.facing_directions`, is
+z), flattened to 66 features per frame and standardised with statistics of the training windows
(stored in the model). So the features do not change under a world yaw or a horizontal shift.

File (:func:`save_classifier`): one dict readable with ``torch.load(weights_only=True)``:
``format`` "primal-action-classifier/1" | ``labels`` | ``model`` (constructor kwargs) |
``state_dict`` | ``config`` | ``metrics``.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from primal.body.skeleton import JOINT_NAMES, NUM_JOINTS, PELVIS
from primal.eval.metrics import facing_directions
from primal.io_utils import atomic_path, load_weights

__all__ = ["FORMAT", "ClassifierFileError", "ActionClassifier", "canonical_joint_features", "windows_of",
           "mirror_features", "predict_probs", "r_precision", "train_classifier", "save_classifier",
           "load_classifier"]

FORMAT = "primal-action-classifier/1"
NUM_FEATURES = NUM_JOINTS * 3
_KEYS = ("format", "labels", "model", "state_dict", "config", "metrics")


class ClassifierFileError(ValueError):
    """A one-line reason why a classifier file cannot be used (names the file)."""


# ----------------------------------------------------------------------------------------------
# features and windows
# ----------------------------------------------------------------------------------------------

def _mirror_permutation() -> list[int]:
    """Joint order after a left-right mirror: every ``left_*`` joint swaps with its ``right_*``."""
    swap = {"left_": "right_", "right_": "left_"}
    out = []
    for name in JOINT_NAMES:
        side = next((s for s in swap if name.startswith(s)), None)
        out.append(JOINT_NAMES.index(swap[side] + name[len(side):]) if side else JOINT_NAMES.index(name))
    return out


MIRROR = tuple(_mirror_permutation())


def _tensor(x: Any) -> torch.Tensor:
    """A tensor of ``x`` (numpy input copied: stores are read-only memory maps)."""
    return x if isinstance(x, torch.Tensor) else torch.from_numpy(np.array(x, np.float32))


def canonical_joint_features(joints: Any) -> torch.Tensor:
    """World joints (B, T, 22, 3), Y-up -> (B, T, 66) float32 in the frame of each sequence's frame 0."""
    j = _tensor(joints).to(torch.float64)
    if j.dim() != 4 or j.shape[-2:] != (NUM_JOINTS, 3):
        raise ValueError(f"joints must be (B, T, {NUM_JOINTS}, 3), got {tuple(j.shape)}")
    origin = j[:, :1, PELVIS].clone()                       # (B, 1, 3)
    origin[..., 1] = 0.0                                   # keep the height
    fx, fz = facing_directions(j[:, :1]).unbind(-1)          # (B, 1) each: frame-0 facing
    p = j - origin[:, :, None]
    x, y, z = p.unbind(-1)
    fx, fz = fx[..., None], fz[..., None]
    rotated = torch.stack([fz * x - fx * z, y, fx * x + fz * z], dim=-1)  # yaw taking (fx, fz) to +z
    return rotated.reshape(*j.shape[:2], NUM_FEATURES).float()


def mirror_features(features: torch.Tensor) -> torch.Tensor:
    """Left-right mirror of canonical features (..., 66): x -> -x and left/right joints swapped."""
    f = features.reshape(*features.shape[:-1], NUM_JOINTS, 3)[..., list(MIRROR), :].clone()
    f[..., 0] = -f[..., 0]
    return f.reshape(features.shape)


def windows_of(joints: Any, window: int, stride: int) -> tuple[torch.Tensor, torch.Tensor]:
    """All ``window``-frame windows at ``stride`` of (B, T, 22, 3), each canonical on its first frame.

    Returns (features (N, window, 66), owner (N,): the sequence index of each window)."""
    j = _tensor(joints)
    if j.dim() != 4:
        raise ValueError(f"joints must be (B, T, {NUM_JOINTS}, 3), got {tuple(j.shape)}")
    if window < 1 or stride < 1:
        raise ValueError(f"window and stride must be >= 1, got {window} and {stride}")
    b, t = j.shape[:2]
    if t < window:
        raise ValueError(f"sequences of {t} frames are shorter than the classifier's window of {window} frames")
    starts = torch.arange(0, t - window + 1, stride)
    idx = starts[:, None] + torch.arange(window)                  # (S, W)
    w = j[:, idx].reshape(b * len(starts), window, NUM_JOINTS, 3)
    return canonical_joint_features(w), torch.arange(b).repeat_interleave(len(starts))


# ----------------------------------------------------------------------------------------------
# the model
# ----------------------------------------------------------------------------------------------

class ActionClassifier(nn.Module):
    """Transformer over a canonical window (B, window, 66) -> logits (B, num_labels)."""

    def __init__(self, num_labels: int, window: int = 30, d_model: int = 64, depth: int = 4, heads: int = 4,
                 ff: int = 128, dropout: float = 0.1) -> None:
        super().__init__()
        self.kwargs = {"num_labels": int(num_labels), "window": int(window), "d_model": int(d_model),
                       "depth": int(depth), "heads": int(heads), "ff": int(ff), "dropout": float(dropout)}
        self.window = int(window)
        self.register_buffer("feat_mean", torch.zeros(NUM_FEATURES))
        self.register_buffer("feat_std", torch.ones(NUM_FEATURES))
        self.inp = nn.Linear(NUM_FEATURES, d_model)
        self.pos = nn.Parameter(torch.randn(window, d_model) * 0.02)
        layer = nn.TransformerEncoderLayer(d_model, heads, ff, dropout, batch_first=True, norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, depth, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(d_model)
        self.head = nn.Linear(d_model, num_labels)

    def set_standardisation(self, features: torch.Tensor) -> None:
        """Feature mean / std over all frames of the training windows (N, window, 66)."""
        flat = features.reshape(-1, NUM_FEATURES).double()
        self.feat_mean.copy_(flat.mean(0).float())
        self.feat_std.copy_(flat.std(0).clamp_min(1e-4).float())

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        if features.shape[-2:] != (self.window, NUM_FEATURES):
            raise ValueError(f"features must be (B, {self.window}, {NUM_FEATURES}), got {tuple(features.shape)}")
        h = self.inp((features - self.feat_mean) / self.feat_std) + self.pos
        return self.head(self.norm(self.encoder(h).mean(dim=1)))


# ----------------------------------------------------------------------------------------------
# prediction and R-precision
# ----------------------------------------------------------------------------------------------

def _sequence_windows(joints: Any, window: int, stride: int) -> tuple[torch.Tensor, torch.Tensor, int]:
    """Windows of a batch (B, T, 22, 3) or of a list of (T_i, 22, 3) sequences; (features, owner, B)."""
    if isinstance(joints, (list, tuple)):
        parts = [windows_of(_tensor(s)[None], window, stride) for s in joints]
        if not parts:
            raise ValueError("no sequences to classify")
        owner = torch.cat([torch.full((len(o),), i) for i, (_, o) in enumerate(parts)])
        return torch.cat([f for f, _ in parts]), owner, len(parts)
    j = _tensor(joints)
    feats, owner = windows_of(j, window, stride)
    return feats, owner, int(j.shape[0])


@torch.no_grad()
def predict_probs(clf: ActionClassifier, joints: Any, stride: int | None = None,
                  batch_size: int = 512) -> torch.Tensor:
    """Per-sequence class probabilities (B, num_labels): mean softmax over its windows.

    ``joints``: (B, T, 22, 3) or a list of (T_i, 22, 3); windows are non-overlapping by default
    (``stride = window``); the model runs in eval mode on at most ``batch_size`` windows at once."""
    was_training = clf.training
    clf.eval()
    device = clf.feat_mean.device
    feats, owner, b = _sequence_windows(joints, clf.window, stride or clf.window)
    probs = torch.cat([clf(feats[i:i + batch_size].to(device)).softmax(-1).cpu()
                       for i in range(0, len(feats), batch_size)])
    total = torch.zeros(b, probs.shape[1]).index_add_(0, owner, probs)
    clf.train(was_training)
    return total / torch.bincount(owner, minlength=b).clamp_min(1)[:, None]


def r_precision(clf: ActionClassifier, joints: Any, labels: Any, stride: int | None = None) -> np.ndarray:
    """Per sequence 1.0 where the top-1 of the mean probabilities is its label, else 0.0 (B,)."""
    pred = predict_probs(clf, joints, stride).argmax(-1).numpy()
    return (pred == np.asarray(labels).reshape(-1)).astype(np.float64)


# ----------------------------------------------------------------------------------------------
# training
# ----------------------------------------------------------------------------------------------

def _training_windows(joints_list: Sequence[Any], labels: Sequence[int], window: int,
                      stride: int) -> tuple[torch.Tensor, torch.Tensor]:
    feats, ys = [], []
    for seq, label in zip(joints_list, labels, strict=True):
        f, _ = windows_of(_tensor(seq)[None], window, stride)
        feats.append(f)
        ys.append(torch.full((len(f),), int(label)))
    if not feats:
        raise ValueError("no training clips")
    return torch.cat(feats), torch.cat(ys)


def train_classifier(joints_list: Sequence[Any], labels: Sequence[int], num_labels: int, *, window: int = 30,
                     stride: int = 5, steps: int = 400, batch_size: int = 64, lr: float = 1e-3, seed: int = 0,
                     d_model: int = 64, depth: int = 4, heads: int = 4, ff: int = 128, dropout: float = 0.1,
                     mirror: bool = True, weight_decay: float = 0.01,
                     progress: bool = False) -> tuple[ActionClassifier, dict]:
    """Train on the overlapping windows of the clips (each (T_i, 22, 3), T_i >= window); seeded.

    AdamW on cross-entropy over random batches of windows (a ``torch.Generator`` seeded with
    ``seed`` draws them and the mirror flips; initialisation and dropout run under the same seed
    in a forked RNG), with a left-right mirror of each window at probability 0.5 when ``mirror``.
    Returns (classifier in eval mode, history {loss: per step, train_accuracy, windows})."""
    feats, ys = _training_windows(joints_list, labels, window, stride)
    if int(ys.max()) >= num_labels or int(ys.min()) < 0:
        raise ValueError(f"labels must be in 0..{num_labels - 1}, got {sorted(set(ys.tolist()))}")
    gen = torch.Generator().manual_seed(int(seed))
    losses = []
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        clf = ActionClassifier(num_labels, window, d_model, depth, heads, ff, dropout)
        clf.set_standardisation(feats)
        opt = torch.optim.AdamW(clf.parameters(), lr=lr, weight_decay=weight_decay)
        clf.train()
        for _ in tqdm(range(int(steps)), desc="classifier", unit="step", disable=not progress):
            idx = torch.randint(len(feats), (min(batch_size, len(feats)),), generator=gen)
            x = feats[idx]
            if mirror:
                flip = torch.rand(len(idx), generator=gen) < 0.5
                x = torch.where(flip[:, None, None], mirror_features(x), x)
            loss = nn.functional.cross_entropy(clf(x), ys[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
    clf.eval()
    with torch.no_grad():
        pred = torch.cat([clf(feats[i:i + 512]).argmax(-1) for i in range(0, len(feats), 512)])
    return clf, {"loss": losses, "train_accuracy": float((pred == ys).double().mean()), "windows": len(feats)}


# ----------------------------------------------------------------------------------------------
# files
# ----------------------------------------------------------------------------------------------

def save_classifier(path: str | Path, clf: ActionClassifier, labels: Sequence[str], config: dict | None = None,
                    metrics: dict | None = None) -> None:
    """Write the classifier atomically to ``path`` (plain values and tensors only)."""
    if len(labels) != clf.kwargs["num_labels"]:
        raise ValueError(f"{len(labels)} labels for a classifier of {clf.kwargs['num_labels']} classes")
    payload = {"format": FORMAT, "labels": [str(x) for x in labels], "model": dict(clf.kwargs),
               "state_dict": {k: v.detach().cpu().clone() for k, v in clf.state_dict().items()},
               "config": dict(config or {}), "metrics": dict(metrics or {})}
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def _read(path: Path) -> dict:
    if not path.is_file():
        raise ClassifierFileError(f"{path}: classifier file not found")
    payload = load_weights(path, ClassifierFileError, "classifier file")
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise ClassifierFileError(f"{path}: not an action classifier file (format {found!r}, expected {FORMAT!r})")
    missing = [k for k in _KEYS if k not in payload]
    if missing:
        raise ClassifierFileError(f"{path}: classifier file lacks {', '.join(missing)}")
    return payload


def load_classifier(path: str | Path, map_location: str = "cpu") -> tuple[ActionClassifier, dict]:
    """(classifier in eval mode, the file's dict); a bad file raises a one-line ClassifierFileError."""
    path = Path(path)
    payload = _read(path)
    try:
        clf = ActionClassifier(**payload["model"])
        clf.load_state_dict(payload["state_dict"])
    except (TypeError, RuntimeError) as err:
        lines = [s.strip() for s in str(err).splitlines() if s.strip()]
        raise ClassifierFileError(f"{path}: weights do not fit the stored model ({lines[-1] if lines else err})") \
            from None
    if len(payload["labels"]) != clf.kwargs["num_labels"]:
        raise ClassifierFileError(f"{path}: {len(payload['labels'])} labels for {clf.kwargs['num_labels']} classes")
    return clf.to(map_location).eval(), payload

