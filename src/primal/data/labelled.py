"""Few-shot labelled motion data (docs/adaptation.md#data): ``<root>/<label>/<any motion file>``.

Every file below a label folder (any depth, any reader format: AMASS npz, .smpl, BVH) is loaded
with the same checks, resampling and skip policy as ``prepare`` (:func:`primal.data.loading.
load_motion`; a bad file is skipped and reported with its reason, or stops the run with
``on_error='raise'``); joints are FK of the parameters. Labels are the folder names, indexed
alphabetically. Each label's clips are split into train and test by a seeded shuffle (at least
one clip stays in train; at least one goes to test when the label has two or more). A label
folder without motion files, or without any readable clip, is an error: a class with no data
cannot be learnt, and silently dropping it would change the label indices.
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from primal.body.models import BodyModel
from primal.data.errors import MotionFileError
from primal.data.loading import MIN_CLIP_FRAMES, MOTION_SUFFIXES, iter_motion_files, load_motion
from primal.data.prepare import fk_joints, notes_and_rejections, torch_threads
from primal.data.store import SequenceRecord, write_split
from primal.io_utils import atomic_path
from primal.motion.layout import FPS


class LabelledDataError(ValueError):
    """The labelled folder cannot be used (one line, names the folder)."""


@dataclass
class LabelledData:
    labels: list[str]                              # alphabetical; a clip's label index is its position
    train: list[SequenceRecord] = field(default_factory=list)   # ``subset`` holds the label
    test: list[SequenceRecord] = field(default_factory=list)
    report: dict = field(default_factory=dict)

    def label_index(self, record: SequenceRecord) -> int:
        return self.labels.index(record.subset)


def _label_files(root: Path) -> tuple[dict[str, list[Path]], list[dict]]:
    """{label: motion files below <root>/<label>} and the stray files directly under root."""
    if not root.is_dir():
        raise LabelledDataError(f"{root}: labelled data folder not found (expected <root>/<label>/<motion files>)")
    folders = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not folders:
        raise LabelledDataError(f"{root}: no label folders (expected <root>/<label>/<motion files>)")
    files = {}
    for folder in folders:
        found = list(iter_motion_files(folder))
        if not found:
            raise LabelledDataError(f"{folder}: label folder {folder.name!r} holds no motion files "
                                    f"({', '.join(MOTION_SUFFIXES)})")
        files[folder.name] = found
    stray = [{"file": p.name, "reason": "not inside a label folder"} for p in sorted(root.iterdir())
             if p.is_file() and p.suffix.lower() in MOTION_SUFFIXES]
    return files, stray


@torch_threads(1)
def read_labelled(root: str | Path, body: BodyModel, fps: float = FPS,
                  test_fraction: float = 0.25, seed: int = 0, on_error: str = "skip",
                  progress: bool = True, joint_map: Sequence[str] | None = None) -> LabelledData:
    """Load, validate and split the labelled clips under ``root`` (see the module docstring);
    ``joint_map``: how BVH skeletons map onto SMPL-X (:func:`primal.data.bvh.read_joint_map`)."""
    if on_error not in ("skip", "raise"):
        raise ValueError(f"on_error must be 'skip' or 'raise', not {on_error!r}")
    if not 0.0 <= test_fraction < 1.0:
        raise ValueError(f"test_fraction must be in [0, 1), got {test_fraction}")
    root = Path(root)
    files, rejected = _label_files(root)
    labels = sorted(files)
    data = LabelledData(labels=labels)
    notes: Counter = Counter()
    per_label = {}
    for li, label in enumerate(labels):
        records = []
        for path in tqdm(files[label], desc=f"read {label}", unit="file", disable=not progress):
            rel = path.relative_to(root).as_posix()
            try:
                m = load_motion(path, body, fps, MIN_CLIP_FRAMES, joint_map)
            except MotionFileError as e:
                if on_error == "raise":
                    raise
                rejected.append({"file": rel, "reason": e.reason})
                continue
            notes.update(m.notes)
            records.append(SequenceRecord(
                name=str(Path(rel).with_suffix("")), subset=label, transl=m.transl,
                pose=np.concatenate([m.root_orient[:, None], m.body_pose], axis=1), joints=fk_joints(body, m),
                betas=m.betas, source_fps=m.source_fps, gender=m.gender, model_type=m.model_type))
        if not records:
            raise LabelledDataError(f"{root / label}: no readable clip for label {label!r} "
                                    f"({len(files[label])} files, all rejected: see the reasons with on_error=raise)")
        order = np.random.default_rng(np.random.SeedSequence([seed, li])).permutation(len(records))
        n_test = 0 if len(records) < 2 else min(len(records) - 1, max(1, int(round(test_fraction * len(records)))))
        test_idx = set(order[:n_test].tolist())
        train = [r for i, r in enumerate(records) if i not in test_idx]
        test = [r for i, r in enumerate(records) if i in test_idx]
        data.train += train
        data.test += test
        per_label[label] = {"index": li, "train_clips": len(train), "test_clips": len(test),
                            "train_frames": sum(len(r.transl) for r in train),
                            "test_frames": sum(len(r.transl) for r in test),
                            "test": [r.name for r in test]}
    data.report = {"root": str(root), "fps": fps, "labels": labels, "per_label": per_label,
                   "accepted": len(data.train) + len(data.test), "rejected_count": len(rejected),
                   "seconds": round(sum(len(r.transl) for r in data.train + data.test) / fps, 2),
                   "notes": dict(notes), "rejected": rejected, "test_fraction": test_fraction, "seed": seed}
    return data


def write_labelled_store(data: LabelledData, store_dir: str | Path) -> None:
    """The split as a prepared store (``train/``, ``test/``; each sequence's subset is its label)."""
    with atomic_path(store_dir) as tmp:
        tmp.mkdir()
        write_split(tmp / "train", data.train)
        write_split(tmp / "test", data.test)


def labelled_report_markdown(report: dict) -> str:
    lines = ["# Labelled data report\n", f"Source: `{report['root']}` (resampled to {report['fps']:g} fps, Y-up); "
             f"{report['accepted']} clips accepted, {report['rejected_count']} rejected, "
             f"{report['seconds']:.1f} s in all\n",
             "| label | index | train clips | test clips | train s | test s |", "|---|---|---|---|---|---|"]
    for label, s in report["per_label"].items():
        lines.append(f"| {label} | {s['index']} | {s['train_clips']} | {s['test_clips']} | "
                     f"{s['train_frames'] / report['fps']:.1f} | {s['test_frames'] / report['fps']:.1f} |")
    return "\n".join(lines + notes_and_rejections(report)) + "\n"
