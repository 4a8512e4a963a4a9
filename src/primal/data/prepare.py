"""Raw motion files -> the prepared store (train/test by subset) and a data report."""
from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from primal.body.models import BodyModel
from primal.body.skeleton import JOINT_NAMES
from primal.data.errors import MotionFileError
from primal.data.loading import MIN_CLIP_FRAMES, iter_motion_files, load_motion
from primal.data.pace_changes import STEADY, pace_changes, pace_lines
from primal.data.store import SequenceRecord, write_split
from primal.io_utils import atomic_path
from primal.motion.layout import FPS

# The corpus range of a body joint (the report's ``corpus`` key; primal.diagnostics.corpus_coverage
# measures real clips against it): percentiles over every training frame of the joint's local rotation.
RANGE_ANGLE_PERCENTILE = 99.5        # the angle limit: this percentile of the angle from the rest pose
RANGE_BOX_PERCENTILES = (0.5, 99.5)  # the box: these percentiles of each rotation-vector component
RANGE_DEFINITION = (
    "per body joint (the 21 joints after the pelvis, whose global orientation is left out): the joint's local "
    "rotation (relative to its parent, as the store holds it) as a rotation vector, axis x angle with the angle "
    "canonicalised into [0, 180] deg, components x/y/z in the parent's frame; the range is the "
    f"{RANGE_ANGLE_PERCENTILE:g}th percentile of the angle (the geodesic distance from the identity, the rest "
    f"pose) and the [{RANGE_BOX_PERCENTILES[0]:g}th, {RANGE_BOX_PERCENTILES[1]:g}th] percentile box of each "
    "component, over every training frame; a frame lies inside when its angle is at most the limit and all "
    "three components lie in the box")


def subset_of(path: Path, root: Path) -> str:
    """AMASS layout ``<root>/<Subset>/<subject>/<seq>.npz``: the first folder below the root."""
    rel = path.relative_to(root)
    return rel.parts[0] if len(rel.parts) > 1 else "_root"


@torch.no_grad()
def fk_joints(body: BodyModel, motion) -> np.ndarray:
    """World FK joints (T, 22, 3) of a loaded motion."""
    betas = torch.from_numpy(np.asarray(motion.betas, np.float32))
    j = body.joints(betas, torch.from_numpy(motion.transl), torch.from_numpy(motion.root_orient),
                    torch.from_numpy(motion.body_pose))
    return j.numpy().astype(np.float32)


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run the block with ``n`` torch intra-op threads (restored afterwards).

    Preparation works file by file on small tensors, which intra-op threads do not speed up; on a
    machine whose cores are busy with other work they slow every op down by a scheduler slice
    (measured: resampling 35x slower with 2 threads on 2 cores loaded by other jobs).
    """
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


@torch_threads(1)
def prepare_store(root: str | Path, store_dir: str | Path, body: BodyModel, train_subsets: Iterable[str],
                  test_subsets: Iterable[str], fps: float = FPS, on_error: str = "skip", progress: bool = True,
                  joint_map: Sequence[str] | None = None) -> dict:
    """Read every motion file under ``root``, write ``store_dir/{train,test}``, return the report.

    Files of subsets in neither list are left out (and counted in the report). With
    ``on_error='skip'`` a bad file is recorded with its reason; with ``'raise'`` it stops the stage.
    Torch runs one intra-op thread meanwhile (see :func:`torch_threads`); the result does not change.
    ``joint_map``: how BVH skeletons map onto SMPL-X (:func:`primal.data.bvh.read_joint_map`).
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: data root not found (data.amass_root or data.raw_dir)")
    train_set, test_set = set(train_subsets), set(test_subsets)
    files = list(iter_motion_files(root))
    if not files:
        raise FileNotFoundError(f"{root}: no .npz, .smpl or .bvh motion files below this folder")
    splits: dict[str, list[SequenceRecord]] = {"train": [], "test": []}
    rejected, excluded, notes = [], Counter(), Counter()
    for path in tqdm(files, desc="prepare", unit="file", disable=not progress):
        subset = subset_of(path, root)
        split = "test" if subset in test_set else "train" if subset in train_set else None
        if split is None:
            excluded[subset] += 1
            continue
        try:
            m = load_motion(path, body, fps, MIN_CLIP_FRAMES, joint_map)
        except MotionFileError as e:
            if on_error == "raise":
                raise
            rejected.append({"file": str(path.relative_to(root)), "reason": e.reason})
            continue
        for n in m.notes:
            notes[n] += 1
        splits[split].append(SequenceRecord(
            name=str(path.relative_to(root).with_suffix("")), subset=subset, transl=m.transl,
            pose=np.concatenate([m.root_orient[:, None], m.body_pose], axis=1), joints=fk_joints(body, m),
            betas=m.betas, source_fps=m.source_fps, gender=m.gender, model_type=m.model_type))
    with atomic_path(store_dir) as tmp:
        tmp.mkdir()
        for split, recs in splits.items():
            write_split(tmp / split, recs)
    return build_report(root, splits, rejected, excluded, notes, fps)


def build_report(root: Path, splits: dict, rejected: list, excluded: Counter, notes: Counter, fps: float) -> dict:
    """Accepted/rejected files, hours and frames per subset, source frame rates; ``corpus``: the training
    split's minutes and its rotation range per body joint (:func:`corpus_report`)."""
    per_subset: dict[str, dict] = defaultdict(lambda: {"sequences": 0, "frames": 0, "hours": 0.0, "split": ""})
    rates: Counter = Counter()
    for split, recs in splits.items():
        for r in recs:
            s = per_subset[r.subset]
            s["sequences"] += 1
            s["frames"] += len(r.transl)
            s["hours"] = round(s["frames"] / fps / 3600, 4)
            s["split"] = split
            rates[f"{r.source_fps:g}"] += 1
    frames = {k: sum(len(r.transl) for r in v) for k, v in splits.items()}
    return {
        "root": str(root), "fps": fps,
        "accepted": sum(len(v) for v in splits.values()), "rejected_count": len(rejected),
        "frames": frames, "hours": {k: round(v / fps / 3600, 4) for k, v in frames.items()},
        "subsets": dict(sorted(per_subset.items())), "source_fps": dict(sorted(rates.items())),
        "excluded_subsets": dict(excluded), "notes": dict(notes), "rejected": rejected,
        "corpus": corpus_report(splits.get("train", []), fps),
    }


def rotation_vectors(pose) -> np.ndarray:
    """Axis-angle (..., 3) -> the same rotations as rotation vectors with the angle in [0, pi] (float64):
    an angle beyond pi (or a whole turn) is wrapped, flipping the axis where it lands beyond pi."""
    v = np.asarray(pose, np.float64)
    theta = np.linalg.norm(v, axis=-1, keepdims=True)
    wrapped = np.remainder(theta, 2 * np.pi)
    canon = np.where(wrapped > np.pi, wrapped - 2 * np.pi, wrapped)  # signed: < 0 flips the axis
    scale = np.divide(canon, theta, out=np.ones_like(theta), where=theta > 0)
    return v * scale


def joint_rotations(pose) -> tuple[np.ndarray, np.ndarray]:
    """Store poses (F, 22, 3) -> the body joints' rotation vectors (F, 21, 3) and angles (F, 21), in degrees."""
    rv = np.degrees(rotation_vectors(np.asarray(pose)[:, 1:]))
    return rv, np.linalg.norm(rv, axis=-1)


def joint_ranges(pose) -> dict[str, dict]:
    """The corpus range of every body joint (:data:`RANGE_DEFINITION`) from store poses (F, 22, 3), in degrees:
    ``{joint: {angle_limit_deg, angle_max_deg, box_lo_deg [x, y, z], box_hi_deg [x, y, z]}}`` ({} without frames)."""
    if len(pose) == 0:
        return {}
    rv, angle = joint_rotations(pose)
    limit, top = np.percentile(angle, RANGE_ANGLE_PERCENTILE, axis=0), angle.max(0)
    lo, hi = np.percentile(rv, RANGE_BOX_PERCENTILES, axis=0)
    return {name: {"angle_limit_deg": float(limit[j]), "angle_max_deg": float(top[j]),
                   "box_lo_deg": [float(x) for x in lo[j]], "box_hi_deg": [float(x) for x in hi[j]]}
            for j, name in enumerate(JOINT_NAMES[1:])}


def inside_range(pose, ranges: dict[str, dict]) -> dict[str, np.ndarray]:
    """Which frames of store poses (F, 22, 3) lie inside the corpus ``ranges`` (:func:`joint_ranges`), per
    body joint: ``{"angle": (F, 21), "box": (F, 21), "inside": (F, 21)}`` booleans (within the angle limit,
    within the box, both)."""
    rv, angle = joint_rotations(pose)
    r = [ranges[name] for name in JOINT_NAMES[1:]]
    limit = np.array([x["angle_limit_deg"] for x in r])
    lo, hi = np.array([x["box_lo_deg"] for x in r]), np.array([x["box_hi_deg"] for x in r])
    within_angle = angle <= limit[None]
    within_box = ((rv >= lo[None]) & (rv <= hi[None])).all(-1)
    return {"angle": within_angle, "box": within_box, "inside": within_angle & within_box}


def corpus_report(records: list, fps: float) -> dict:
    """The training corpus's own statistics: sequences, frames and minutes, how it changes pace
    (:func:`primal.data.pace_changes.pace_changes`) and every body joint's range (:func:`joint_ranges`,
    rounded to 0.01 deg)."""
    pose = (np.concatenate([r.pose for r in records]) if records else np.zeros((0, 22, 3), np.float32))
    rnd = lambda x: [round(v, 2) for v in x] if isinstance(x, list) else round(x, 2)  # noqa: E731
    return {"split": "train", "sequences": len(records), "frames": int(len(pose)),
            "minutes": round(len(pose) / fps / 60, 2), "paces": pace_changes([r.transl for r in records], fps),
            "definition": RANGE_DEFINITION,
            "angle_percentile": RANGE_ANGLE_PERCENTILE, "box_percentiles": list(RANGE_BOX_PERCENTILES),
            "joints": {j: {k: rnd(v) for k, v in r.items()} for j, r in joint_ranges(pose).items()}}


def report_markdown(report: dict) -> str:
    """A human-readable data report."""
    lines = ["# Data report\n", f"Source: `{report['root']}` (resampled to {report['fps']:g} fps, Y-up)\n",
             f"- accepted files: {report['accepted']}; rejected: {report['rejected_count']}",
             f"- frames: train {report['frames']['train']}, test {report['frames']['test']} "
             f"({report['hours']['train']:.3f} h / {report['hours']['test']:.3f} h)\n",
             "| subset | split | sequences | frames | hours |", "|---|---|---|---|---|"]
    for name, s in report["subsets"].items():
        lines.append(f"| {name} | {s['split']} | {s['sequences']} | {s['frames']} | {s['hours']:.3f} |")
    lines.append("\nSource frame rates (files): " + ", ".join(f"{k} fps x{v}" for k, v in report["source_fps"].items()))
    if report["excluded_subsets"]:
        lines.append("\nSubsets in neither split (left out): " +
                     ", ".join(f"{k} ({v})" for k, v in report["excluded_subsets"].items()))
    return "\n".join(lines + notes_and_rejections(report) + corpus_lines(report)) + "\n"


def corpus_lines(report: dict) -> list[str]:
    """The Markdown lines of a data report's corpus statistics (empty for a report without them)."""
    c = report.get("corpus")
    if not c:
        return []
    lines = ["\n## Training corpus\n", f"Training motion: {c['minutes']:.2f} min ({c['sequences']} sequences, "
             f"{c['frames']} frames at {report['fps']:g} fps).\n"]
    if c.get("paces"):
        lines += ["How it changes pace: per band of walking speed (the mean horizontal root speed over half a second), "
                  f"the training frames whose next half second keeps that mean within {STEADY:.0%}, rises above or "
                  "falls below it.\n", *pace_lines(c["paces"]), ""]
    lines += ["### Its rotation range per body joint\n", f"Range: {c['definition']}.\n"]
    if not c["joints"]:
        return lines + ["(no training frames: no range)"]
    lines += [f"| joint | angle p{c['angle_percentile']:g} (deg) | angle max (deg) | x box (deg) | y box (deg) "
              "| z box (deg) |", "|---|---:|---:|---:|---:|---:|"]
    for name, r in c["joints"].items():
        box = " | ".join(f"[{a:.1f}, {b:.1f}]" for a, b in zip(r["box_lo_deg"], r["box_hi_deg"]))
        lines.append(f"| {name} | {r['angle_limit_deg']:.1f} | {r['angle_max_deg']:.1f} | {box} |")
    return lines


def notes_and_rejections(report: dict) -> list[str]:
    """The Markdown lines of a data report's reader notes and rejected files (empty when none)."""
    lines = []
    if report["notes"]:
        lines.append("\nNotes: " + "; ".join(f"{k} ({v} files)" for k, v in report["notes"].items()))
    if report["rejected"]:
        lines += ["\n## Rejected files\n", "| file | reason |", "|---|---|"]
        lines += [f"| {r['file']} | {r['reason']} |" for r in report["rejected"]]
    return lines
