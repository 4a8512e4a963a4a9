"""Benchmark: data preparation throughput (read + resample + FK) and batched FK.

Writes ``--files`` AMASS-layout SMPL-X N ``.npz`` files (half at 120 fps, half at 100 fps; Z-up,
float64, uncompressed, all the per-frame members a real ``*_stageii.npz`` has) into a temp dir,
then times

  prepare_store   ``primal.data.prepare.prepare_store`` end to end (what `dvc repro prepare` runs)
  read            ``read_motion`` of every file (open, check, Z-up -> Y-up)
  resample        ``resample`` of the read motions to 30 fps (slerp + lerp)
  fk              ``fk_joints`` of the resampled motions (the store's joints channel)
  fk_batched      ``MannequinBody.joints_from_rotmats`` on a 4096 x 16-frame float32 batch

and projects the wall time of ``prepare_store`` for the full AMASS (~4 M frames at 30 fps) from the
output frames per second. Clip lengths default to 4-22 s (mean 13 s, about AMASS's mean), so the
per-file costs weigh as they do on AMASS. Files are read from the page cache: the numbers exclude
a cold disk (see ``bytes_per_output_frame`` in the JSON to size that). Wall clock and process CPU
time are both recorded (the machine may be shared: compare CPU times across runs).

  python benchmarks/prepare.py                  # ~1-2 min; writes reports/benchmarks/prepare.json
  python benchmarks/prepare.py --files 200 --fk-threads 1
"""
from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from primal.body.models import MannequinBody  # noqa: E402
from primal.body.rotations import aa_to_mat  # noqa: E402
from primal.data.amass import amass_members  # noqa: E402
from primal.data.loading import iter_motion_files  # noqa: E402
from primal.data.prepare import fk_joints, prepare_store, torch_threads  # noqa: E402
from primal.data.readers import read_motion  # noqa: E402
from primal.data.resample import resample  # noqa: E402
from primal.io_utils import write_json  # noqa: E402

AMASS_FRAMES = 4_000_000  # ~37 h of AMASS at 30 fps
TARGET_S = 600.0          # 10 minutes on 2 cores
TRAIN, TEST = ("CMU", "BMLrub", "ACCAD"), ("SFU",)


def amass_file(path: Path, seconds: float, fps: float, rng: np.random.Generator, body: MannequinBody) -> int:
    """One AMASS SMPL-X N ``stageii.npz``: a smooth random motion, Z-up; returns its frame count."""
    n = max(2, int(round(seconds * fps)))
    t = np.arange(n)[:, None] / fps
    freq = rng.uniform(0.3, 1.5, (1, 63))
    body_pose = 0.3 * np.sin(2 * np.pi * freq * t + rng.uniform(0, 2 * np.pi, (1, 63)))
    yaw = 0.4 * t[:, 0] + rng.uniform(0, 2 * np.pi)
    root_y = np.stack([0.05 * np.sin(3 * t[:, 0]), yaw, 0.05 * np.cos(2 * t[:, 0])], 1)  # Y-up
    transl_y = np.concatenate([0.8 * np.sin(yaw)[:, None] * t, 0.9 + 0.02 * np.sin(8 * t),
                               0.8 * np.cos(yaw)[:, None] * t], 1)
    betas = rng.normal(0, 0.7, 16)
    with torch.no_grad():
        pelvis = body.pelvis_rest(torch.as_tensor(betas[:10], dtype=torch.float32)).double().numpy()
    hand = np.repeat(0.1 * rng.normal(size=(1, 90)), n, axis=0)  # constant
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **amass_members(root_y, transl_y, body_pose, betas, pelvis, fps, pose_hand=hand),
             mocap_time_length=np.array(n / fps), markers_latent=rng.normal(size=(53, 3)),
             latent_labels=np.array([f"m{i}" for i in range(53)]))
    return n


def write_dataset(root: Path, files: int, seconds: tuple[float, float], seed: int, body: MannequinBody) -> dict:
    rng = np.random.default_rng(seed)
    subsets = TRAIN + TEST
    frames = 0
    for i in range(files):
        subset = subsets[i % len(subsets)]
        fps = 120.0 if i % 2 == 0 else 100.0
        frames += amass_file(root / subset / f"subject_{i % 7:02d}" / f"clip_{i:04d}_stageii.npz",
                             float(rng.uniform(*seconds)), fps, rng, body)
    nbytes = sum(p.stat().st_size for p in root.rglob("*.npz"))
    return {"files": files, "source_frames": frames, "bytes": nbytes}


class Timer:
    """Wall clock and process CPU time of a block."""

    def __enter__(self) -> "Timer":
        self.w, self.c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall, self.cpu = time.perf_counter() - self.w, time.process_time() - self.c


def best(fn, repeats: int) -> tuple[Timer, object]:
    """The repeat with the least CPU time (the least disturbed by other jobs), and its result."""
    runs = []
    for _ in range(repeats):
        with Timer() as tm:
            out = fn()
        runs.append((tm, out))
    return min(runs, key=lambda r: r[0].cpu)


def bench_stages(raw: Path, body: MannequinBody, repeats: int) -> tuple[dict, int]:
    """read, resample and FK separately, one torch thread (as ``prepare_store`` runs them)."""
    paths = list(iter_motion_files(raw))
    with torch_threads(1):
        t_read, motions = best(lambda: [read_motion(p, body) for p in paths], repeats)
        t_res, res = best(lambda: [resample(m, 30.0) for m in motions], repeats)
        t_fk, _ = best(lambda: [fk_joints(body, m) for m in res], repeats)
    out_frames = sum(m.num_frames for m in res)
    return {"read": t_read, "resample": t_res, "fk": t_fk}, out_frames


def bench_fk_batched(body: MannequinBody, batch: int, frames: int, repeats: int, threads: int) -> Timer:
    g = torch.Generator().manual_seed(0)
    betas = torch.randn(batch, 1, 10, generator=g)
    transl = torch.randn(batch, frames, 3, generator=g)
    rot = aa_to_mat(0.5 * torch.randn(batch, frames, 22, 3, generator=g))
    with torch.no_grad(), torch_threads(threads):
        body.joints_from_rotmats(betas, transl, rot)  # warm-up
        tm, _ = best(lambda: body.joints_from_rotmats(betas, transl, rot), repeats)
    return tm


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--files", type=int, default=60)
    ap.add_argument("--seconds", type=float, nargs=2, default=(4.0, 22.0), metavar=("MIN", "MAX"))
    ap.add_argument("--repeats", type=int, default=3, help="runs of each stage; the least-CPU one is kept")
    ap.add_argument("--fk-threads", default="1,2", help="torch threads for the batched FK")
    ap.add_argument("--fk-batch", type=int, nargs=2, default=(4096, 16), metavar=("B", "T"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "reports/benchmarks/prepare.json"))
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    body = MannequinBody()
    tmp = Path(tempfile.mkdtemp(prefix="primal-bench-prepare-"))
    try:
        raw = tmp / "raw"
        data = write_dataset(raw, args.files, tuple(args.seconds), args.seed, body)
        prepare_store(raw, tmp / "store", body, TRAIN, TEST, progress=False)  # warm-up (imports, caches)
        t_all, report = best(lambda: prepare_store(raw, tmp / "store", body, TRAIN, TEST, progress=False),
                             args.repeats)
        stages, out_frames = bench_stages(raw, body, args.repeats)
        assert out_frames == sum(report["frames"].values()) and report["rejected_count"] == 0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    b, f = args.fk_batch
    fk_threads = [int(t) for t in args.fk_threads.split(",")]
    t_fk = {t: bench_fk_batched(body, b, f, args.repeats, t) for t in fk_threads}

    def row(name: str, tm: Timer, frames: int) -> dict:
        return {"stage": name, "wall_s": tm.wall, "cpu_s": tm.cpu, "frames": frames,
                "frames_per_s_wall": frames / tm.wall, "frames_per_s_cpu": frames / tm.cpu}

    rows = [row("prepare_store", t_all, out_frames)]
    rows += [row(k, v, out_frames) for k, v in stages.items()]
    rows += [row(f"fk_batched {b}x{f} threads={t}", t_fk[t], b * f) for t in fk_threads]
    proj_wall = AMASS_FRAMES / rows[0]["frames_per_s_wall"]
    proj_cpu = AMASS_FRAMES / rows[0]["frames_per_s_cpu"]
    result = {
        "benchmark": "prepare", "torch": torch.__version__, "default_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(), "machine": platform.machine(),
        "loadavg_before": load_before, "loadavg_after": os.getloadavg(),
        "dataset": {**data, "output_frames": out_frames, "seconds_range": list(args.seconds),
                    "source_fps": [120.0, 100.0], "bytes_per_output_frame": data["bytes"] / out_frames},
        "note": "frames = output frames at 30 fps (fk_batched: frames in the batch); files in the page cache",
        "stages": rows,
        "projection": {"amass_output_frames": AMASS_FRAMES, "prepare_store_wall_s": proj_wall,
                       "prepare_store_cpu_s": proj_cpu, "target_s": TARGET_S,
                       "meets_target": bool(proj_wall <= TARGET_S),
                       "per_file_ms_cpu": 1e3 * t_all.cpu / args.files},
    }
    print(f"{args.files} files ({data['source_frames']} source frames at 120/100 fps -> {out_frames} at 30 fps, "
          f"{data['bytes'] / 2**20:.1f} MiB), {os.cpu_count()} cores")
    print("| stage | wall s | CPU s | frames | frames/s (wall) | frames/s (CPU) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['stage']} | {r['wall_s']:.3f} | {r['cpu_s']:.3f} | {r['frames']} | "
              f"{r['frames_per_s_wall']:,.0f} | {r['frames_per_s_cpu']:,.0f} |")
    print(f"projected prepare_store for {AMASS_FRAMES / 1e6:g} M output frames: {proj_wall / 60:.1f} min wall "
          f"({proj_cpu / 60:.1f} min CPU, one process); target {TARGET_S / 60:g} min on 2 cores: "
          f"{'met' if result['projection']['meets_target'] else 'MISSED'}")
    print(f"load average before {load_before[0]:.2f}, after {result['loadavg_after'][0]:.2f} ({os.cpu_count()} cores)")
    write_json(args.out, result)
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
