"""Corpus coverage: how far the training corpus is from real motion (``pipelines/corpus_coverage.py``, not a DVC stage).

    python pipelines/corpus_coverage.py profile=cpu

The yardstick of the synthetic corpus: per body joint, the share of real-clip frames whose local
rotation lies inside the training corpus's range (:data:`primal.data.prepare.RANGE_DEFINITION`, the
data report's ``corpus`` key, computed here from the prepared train split), worst joints first,
beside the same share for the synthetic test split and the training frames themselves; and the
distribution (percentiles 50/90/99) of every frame's nearest-training-pose distance
(:class:`primal.eval.metrics.PoseManifold`, the ARD's licence-free distance), real clips against the
synthetic test split. The target: at least ``target`` (95 %) of the real frames inside the range for
every body joint. Last, the normaliser's reach (:mod:`primal.diagnostics.normaliser_reach`): the real
clips' largest |z| per channel group under the statistics pretraining fits (target: |z| <= 10).

The clips (``diagnostics.corpus_coverage.clips_dir``, by default the real seeds' folder, outside the
repository: a clone may lack them, so no DVC stage reads them): every motion file below it that the
project's readers read (``clips: null``) or the listed ones, each through :func:`load_motion` at 30 fps
as the real-seed rows read them; a file they refuse is listed with its reason. Real frames are pooled
(each 30 fps frame counts once). Writes ``<out_dir>/coverage.{md,csv,json}`` and ``manifest.json``
(the sha256 of every clip and of the train and test stores) at once. Without the clips folder it
says so in one line and writes nothing.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from primal.body.skeleton import JOINT_NAMES
from primal.data.errors import MotionFileError
from primal.data.loading import iter_motion_files, load_motion
from primal.data.prepare import RANGE_ANGLE_PERCENTILE, RANGE_DEFINITION, inside_range, joint_ranges, joint_rotations
from primal.diagnostics.context import Context, make_context
from primal.diagnostics.normaliser_reach import STRIDE, clip_states, fitted_normalizer, z_reach
from primal.diagnostics.outputs import write_outputs
from primal.eval.protocols import build_pose_distance, finite_or_none
from primal.io_utils import file_sha256, folder_sha256
from primal.motion.layout import FPS
from primal.report.tables import Table
from primal.stages.common import body_from_cfg, tracked

PERCENTILES = (50, 90, 99)   # of the nearest-training-pose distances
BODY_JOINTS = JOINT_NAMES[1:]
TEST_LABEL = "synthetic test split"
REAL_LABEL = "real clips (all)"


def clip_names(clips: Path, names) -> list[str]:
    """The clips to read: ``names`` (relative to ``clips``) or, when None, every motion file below ``clips``."""
    if names is not None:
        return [str(n) for n in names]
    return [p.relative_to(clips).as_posix() for p in iter_motion_files(clips)]


def read_motions(clips: Path, names: list[str], body) -> tuple[dict, list[dict]]:
    """Every clip the readers read, at 30 fps -> ({clip: Motion}, rejected [{clip, reason}])."""
    motions, rejected = {}, []
    for name in names:
        try:
            motions[name] = load_motion(clips / name, body, fps=FPS)
        except (MotionFileError, FileNotFoundError) as err:
            rejected.append({"clip": name, "reason": getattr(err, "reason", None) or str(err)})
    return motions, rejected


def store_pose(m) -> np.ndarray:
    """A motion's poses in the store's layout (T, 22, 3: root orientation, then the 21 body joints)."""
    return np.concatenate([np.asarray(m.root_orient)[:, None], np.asarray(m.body_pose)], axis=1)


def read_clips(clips: Path, names: list[str], body) -> tuple[dict[str, np.ndarray], list[dict]]:
    """Poses in the store's layout at 30 fps of every clip the readers read -> ({clip: pose}, rejected)."""
    motions, rejected = read_motions(clips, names, body)
    return {n: store_pose(m) for n, m in motions.items()}, rejected


def _share(inside: np.ndarray) -> np.ndarray | None:
    return inside.mean(0) if len(inside) else None


def joint_coverage(ranges: dict, real: dict[str, np.ndarray], test: np.ndarray, train: np.ndarray,
                   target: float) -> list[dict]:
    """Per body joint: the corpus angle limit, the real frames' angles (p50, p99), the shares of real
    frames inside the range (pooled; within the angle limit, within the box, both), the clips with the
    fewest inside (several on a tie), the shares of the test and training frames inside, and whether
    the real share meets ``target``; worst joints first (ties in skeleton order)."""
    pooled = np.concatenate(list(real.values()))
    r = inside_range(pooled, ranges)
    _, angle = joint_rotations(pooled)
    clip_in = {name: inside_range(p, ranges)["inside"].mean(0) for name, p in real.items()}
    test_in = _share(inside_range(test, ranges)["inside"]) if len(test) else None
    train_in = _share(inside_range(train, ranges)["inside"])
    rows = []
    for j, joint in enumerate(BODY_JOINTS):
        low = min(float(v[j]) for v in clip_in.values())
        worst = [n for n, v in clip_in.items() if float(v[j]) == low]
        real_in = float(r["inside"][:, j].mean())
        rows.append({"joint": joint, "angle_limit_deg": ranges[joint]["angle_limit_deg"],
                     "real_angle_p50_deg": float(np.percentile(angle[:, j], 50)),
                     "real_angle_p99_deg": float(np.percentile(angle[:, j], 99)),
                     "real_inside": real_in, "real_within_angle": float(r["angle"][:, j].mean()),
                     "real_within_box": float(r["box"][:, j].mean()),
                     "worst_clips": worst, "worst_clip_inside": low,
                     "test_inside": None if test_in is None else float(test_in[j]),
                     "train_inside": float(train_in[j]), "passes": real_in >= target})
    return sorted(rows, key=lambda x: (x["real_inside"], BODY_JOINTS.index(x["joint"])))


def distance_rows(pose_distance, sets: dict[str, np.ndarray]) -> list[dict]:
    """Per set of store poses (F, 22, 3): its frames and the percentiles :data:`PERCENTILES` of their
    nearest-training-pose distances (mean geodesic angle per body joint, deg)."""
    rows = []
    for name, pose in sets.items():
        if not len(pose):
            continue
        body = np.array(pose[:, 1:], np.float32)  # a writable copy (the store's arrays are read-only maps)
        d = np.degrees(pose_distance.distance(body, rep="aa").numpy())
        rows.append({"set": name, "frames": int(len(pose)),
                     **{f"p{q}_deg": float(np.percentile(d, q)) for q in PERCENTILES}})
    return rows


def worst_clips(row: dict, clips: int) -> str:
    """A row's worst clip, or how many tie for it."""
    w = row["worst_clips"]
    return w[0] if len(w) == 1 else f"{len(w)} of {clips} clips"


def coverage_tables(report: dict, notes: list[str]) -> tuple[Table, Table]:
    """The per-joint coverage table and the nearest-training-pose distance table of a coverage report."""
    c, t = report["corpus"], report["target"]
    clips = ", ".join(f"{n} ({f})" for n, f in report["clips"].items())
    refused = (" Not read: " + "; ".join(f"{x['clip']} ({x['reason']})" for x in report["rejected"]) + "."
               if report["rejected"] else "")
    passing = sum(r["passes"] for r in report["joints"])
    cols = ["Joint", f"Corpus angle limit (p{RANGE_ANGLE_PERCENTILE:g}, deg)", "Real angle p50 (deg)",
            "Real angle p99 (deg)", "Real frames inside", "Within the angle limit", "Within the box",
            "Worst clip (its frames inside)", "Test frames inside", "Training frames inside", f"Target (>= {t:.0%})"]
    fm = ["", ".1f", ".1f", ".1f", ".1%", ".1%", ".1%", "", ".1%", ".1%", ""]
    body = [[r["joint"], r["angle_limit_deg"], r["real_angle_p50_deg"], r["real_angle_p99_deg"], r["real_inside"],
             r["real_within_angle"], r["real_within_box"],
             f"{worst_clips(r, len(report['clips']))} ({r['worst_clip_inside']:.0%})",
             r["test_inside"], r["train_inside"], "pass" if r["passes"] else "fail"] for r in report["joints"]]
    caption = (f"Profile: {report['profile']}; data: {report['data']}. Corpus: the prepared train split "
               f"{c['store']} ({c['sequences']} sequences, {c['frames']} frames, {c['minutes']:.1f} min at {FPS:g} fps). "
               f"Real clips ({len(report['clips'])}, never trained on) from {report['clips_dir']}, read at {FPS:g} fps, "
               f"frames pooled (each counts once), {report['real_frames']} frames: {clips}.{refused} "
               f"Range: {RANGE_DEFINITION}. Within the angle limit / the box: the two conditions apart. "
               f"Test / training frames inside: the synthetic test split ({report['test_frames']} frames) and the "
               f"training frames themselves against the same range (by its percentiles the training frames lie "
               f"outside in up to 3.5 % of frames). Target: at least {t:.0%} of the real frames inside the range for "
               f"every body joint; {passing} of {len(report['joints'])} joints pass. Worst joints first. "
               "Nearest-training-pose distances: the table below.")
    coverage = Table("coverage", "How much real motion lies inside the training corpus's range, per body joint",
                     cols, body, fm, caption, notes)
    n = report["nearest_pose"]
    ref = n["reference"]
    dist_caption = (f"Every frame's distance to its nearest training pose: the mean geodesic angle per body joint "
                    f"(deg) to the nearest of {ref['reference_poses']} training poses (of {ref['reference_total']}; "
                    f"primal.eval.metrics.PoseManifold, the ARD's licence-free distance), percentiles over the frames; "
                    f"the real clips (pooled and each) against the synthetic test split's frames (never trained on).")
    dist = Table("nearest_pose", "Nearest-training-pose distance: real clips vs the synthetic test split",
                 ["Frames", "Count", *(f"p{q} (deg/joint)" for q in n["percentiles"])],
                 [[r["set"], r["frames"], *(r[f"p{q}_deg"] for q in n["percentiles"])] for r in n["rows"]],
                 ["", "", *[".2f"] * len(n["percentiles"])], dist_caption, [])
    return coverage, dist


def normaliser_reach(cfg: DictConfig, train_store, motions: dict, body) -> dict:
    """The real clips' largest |z| per channel group under the statistics pretraining fits
    (:mod:`primal.diagnostics.normaliser_reach`)."""
    from primal.data.dataset import window_statistics

    vel_scale = FPS if cfg.data.vel_unit == "m/s" else 1.0
    horizon = int(cfg.data.horizon)
    stats = window_statistics(train_store, horizon, body, cfg.data.shape_noise, vel_scale, seed=cfg.seed)
    states = {n: clip_states(m, body, horizon, vel_scale) for n, m in motions.items()}
    return z_reach(states, fitted_normalizer(*stats, vel_scale), vel_scale)


def reach_table(report: dict) -> Table:
    """The normaliser's reach: per channel group, the floor and the real clips' largest |z|."""
    r = report["normaliser"]
    body = [[g["group"], f"{g['floor']:g} {g['unit']}", f"{g['at_floor']} of {g['channels']}", g["max_abs_z"],
             g["clip"], g["channel"], "pass" if g["max_abs_z"] <= r["target"] else "fail"] for g in r["groups"]]
    caption = (f"Profile: {report['profile']}; data: {report['data']}. Every window (stride {STRIDE} frames) of "
               f"each real clip, canonicalised as training windows are, standardised with the mean and the floored "
               f"std pretraining fits on the train split (primal.data.dataset.window_statistics, the training seed; "
               f"primal.motion.normalization.std_floor). Target: every channel of every clip within |z| <= "
               f"{r['target']:g}; largest |z| over all channels: {r['max_abs_z']:.2f}.")
    return Table("normaliser", "How far real states reach in the normaliser's units (|z|), per channel group",
                 ["Channel group", "Std floor", "Channels at the floor", "Real clips' largest |z|", "Clip",
                  "Channel", f"Target (<= {r['target']:g})"], body, ["", "", "", ".2f", "", "", ""], caption, [])


def manifest(ctx: Context, clips_dir: str, clips: Path, names: list[str]) -> dict:
    """What the coverage was computed from: the sha256 of every clip and of the train and test stores."""
    stores = {split: {"path": ctx.relative(ctx.store(split).root), "sha256": folder_sha256(ctx.store(split).root)}
              for split in ("train", "test")}
    return {"profile": ctx.profile, "clips_dir": clips_dir,
            "clips": {n: file_sha256(clips / n) if (clips / n).is_file() else None for n in names}, "stores": stores}


def run(cfg: DictConfig, root: Path) -> None:
    """The coverage of the real clips by the training corpus -> ``diagnostics.corpus_coverage.out_dir``."""
    c = cfg.diagnostics.corpus_coverage
    clips = (Path(root) / c.clips_dir).resolve()
    if not clips.is_dir():
        print(f"corpus_coverage: skipped, no clips at {c.clips_dir} ({clips} not found)")
        return
    ctx = make_context(cfg, root)
    names = clip_names(clips, c.clips)
    body = body_from_cfg(cfg)
    motions, rejected = read_motions(clips, names, body)
    real = {n: store_pose(m) for n, m in motions.items()}
    if not real:
        print(f"corpus_coverage: skipped, no readable clip at {c.clips_dir} ({len(rejected)} refused)")
        return
    train_store, test = ctx.store("train"), np.asarray(ctx.store("test").pose)
    train = np.asarray(train_store.pose)
    if not len(train):
        raise ValueError(f"{train_store.root}: the prepared train split holds no frames: no corpus range")
    ranges = joint_ranges(train)
    target = float(c.target)
    with tracked(cfg, "corpus_coverage", source=str(c.clips_dir)) as run_:
        joints = joint_coverage(ranges, real, test, train, target)
        pm = build_pose_distance(train_store, "manifold", c.max_poses, ctx.seed, "mean", int(c.candidates), None,
                                 ctx.device)
        sets = {TEST_LABEL: test, REAL_LABEL: np.concatenate(list(real.values())), **real}
        report = finite_or_none({
            "profile": ctx.profile, "data": ctx.data, "clips_dir": str(c.clips_dir),
            "clips": {n: int(len(p)) for n, p in real.items()}, "rejected": rejected,
            "real_frames": int(sum(len(p) for p in real.values())), "test_frames": int(len(test)),
            "definition": RANGE_DEFINITION, "target": target,
            "passes": all(r["passes"] for r in joints), "failing_joints": [r["joint"] for r in joints if not r["passes"]],
            "corpus": {"store": ctx.relative(train_store.root), "sequences": len(train_store), "frames": int(len(train)),
                       "minutes": len(train) / FPS / 60, "ranges": ranges},
            "joints": joints, "seed": ctx.seed,
            "nearest_pose": {"unit": "deg/joint", "percentiles": list(PERCENTILES), "reference": pm.describe(),
                             "rows": distance_rows(pm, sets)},
            "normaliser": normaliser_reach(cfg, train_store, motions, body)})
        coverage, dist = coverage_tables(report, ctx.notes)
        reach = reach_table(report)
        out_dir = ctx.root / c.out_dir
        run_.log_metrics({"joints_passing": sum(r["passes"] for r in joints),
                          "min_real_inside": min(r["real_inside"] for r in joints),
                          "real_max_abs_z": report["normaliser"]["max_abs_z"]})

        def tables(tmp: Path) -> None:  # one Markdown file of the three tables, the coverage CSV
            (tmp / "coverage.md").write_text("\n".join(t.to_markdown() for t in (coverage, dist, reach)))
            (tmp / "coverage.csv").write_text(coverage.to_csv())
        write_outputs(out_dir, run_, "diagnostics/corpus_coverage", extra=tables,
                      documents={"coverage.json": report, "manifest.json": manifest(ctx, str(c.clips_dir), clips, names)},
                      log=["coverage.md", "coverage.json", "manifest.json"])
    print(f"wrote {out_dir}/coverage.md ({sum(r['passes'] for r in joints)} of {len(joints)} joints meet the target)")
