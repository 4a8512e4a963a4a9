"""Writing the dataset: a clip's AMASS SMPL-X N members, the size presets, and the files under
``<Subset>/<subject>/`` with their manifest."""
from __future__ import annotations

import json
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from multiprocessing import get_context
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from primal.body.models import BodyModel, MannequinBody
from primal.data.amass import amass_members
from primal.data.synthetic.common import (FRAME_RATES, KINDS, MANIFEST_NAME, MIN_SECONDS, PROFILES, TEST_SUBSETS,
                                          TRAIN_SUBSETS, SyntheticProfile, SyntheticSequence)
from primal.data.synthetic.sequence import generate_sequence
from primal.data.synthetic.shapes import SHAPE_BETAS, sample_betas
from primal.io_utils import atomic_path


def amass_arrays(seq: SyntheticSequence, body: BodyModel | None = None) -> dict[str, np.ndarray]:
    """The AMASS SMPL-X N members of a clip (:func:`primal.data.amass.amass_members`)."""
    body = body if body is not None else MannequinBody()
    with torch.no_grad():
        pelvis = body.pelvis_rest(torch.as_tensor(seq.betas[:SHAPE_BETAS], dtype=torch.float32)).double().numpy()
    return amass_members(seq.root_orient, seq.transl, seq.body_pose, seq.betas, pelvis, seq.fps)


def _resolve_sizes(num_sequences_per_subset: dict[str, int] | int | str | SyntheticProfile,
                   seconds: float | tuple[float, float] | None) -> tuple[dict[str, int], tuple[float, float], int]:
    if isinstance(num_sequences_per_subset, (int, np.integer)) and not isinstance(num_sequences_per_subset, bool):
        num_sequences_per_subset = {s: int(num_sequences_per_subset) for s in TRAIN_SUBSETS + TEST_SUBSETS}
    if isinstance(num_sequences_per_subset, str):
        if num_sequences_per_subset not in PROFILES:
            raise ValueError(f"unknown synthetic profile {num_sequences_per_subset!r}; known: {', '.join(PROFILES)}")
        num_sequences_per_subset = PROFILES[num_sequences_per_subset]
    if isinstance(num_sequences_per_subset, SyntheticProfile):
        prof = num_sequences_per_subset
        sizes, secs, subjects = dict(prof.sequences), prof.seconds, prof.subjects
    else:
        sizes, secs, subjects = dict(num_sequences_per_subset), (20.0, 30.0), 4
    if seconds is not None:
        secs = (float(seconds), float(seconds)) if np.isscalar(seconds) else (float(seconds[0]), float(seconds[1]))
    if secs[0] < MIN_SECONDS or secs[1] < secs[0]:
        raise ValueError(f"seconds must be >= {MIN_SECONDS:g} and (min, max) ordered, got {secs}")
    for name, k in sizes.items():
        if int(k) < 0 or "/" in name or name in ("", ".", ".."):
            raise ValueError(f"bad subset entry {name!r}: {k}")
    return {k: int(v) for k, v in sizes.items()}, secs, max(1, int(subjects))


_WORKER: dict = {}   # a worker process's body model and calibration cache (:func:`_start_worker`)


def _start_worker(body: BodyModel) -> None:
    torch.set_num_threads(1)  # one process per core
    _WORKER.update(body=body, cache={})


def _worker_job(job: tuple) -> dict:
    return _write_sequence(*job, body=_WORKER["body"], cache=_WORKER["cache"])


def _write_sequence(tmp: Path, subset: str, key: list[int], kind: str, rate: float, subj: int, betas: np.ndarray,
                    secs: tuple[float, float], compress: bool, *, body: BodyModel, cache: dict) -> dict:
    """Generate clip ``key`` = (seed, subset index, i) of ``subset``, write its npz under ``tmp``; its manifest entry."""
    rng = np.random.default_rng(np.random.SeedSequence(key))
    length = float(rng.uniform(*secs)) if secs[1] > secs[0] else secs[0]
    seq = generate_sequence(kind, length, rate, betas, rng, body=body, _cache=cache)
    subject = f"subject_{subj + 1:02d}"
    rel = Path(subset) / subject / f"{kind}_{key[2]:02d}_stageii.npz"
    (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
    (np.savez_compressed if compress else np.savez)(tmp / rel, **amass_arrays(seq, body))
    return {"path": rel.as_posix(), "subset": subset, "subject": subject, "kind": kind,
            "fps": rate, "frames": seq.num_frames, "seconds": seq.num_frames / rate,
            "betas": [round(float(b), 6) for b in seq.betas],
            "split": "test" if subset in TEST_SUBSETS else "train",
            "segments": [asdict(sg) for sg in seq.segments]}


def generate_dataset(out_dir: str | Path,
                     num_sequences_per_subset: dict[str, int] | int | str | SyntheticProfile = "cpu",
                     seconds: float | tuple[float, float] | None = None, seed: int = 0,
                     fps: float | Sequence[float] = FRAME_RATES, kinds: Sequence[str] | None = None,
                     body: BodyModel | None = None, subjects: int | None = None, compress: bool = True,
                     workers: int = 1) -> dict:
    """Write the synthetic AMASS-layout dataset under ``out_dir`` (replaced atomically); return the manifest.

    ``num_sequences_per_subset``: a profile name (``smoke``, ``cpu``), a ``SyntheticProfile``, a
    ``{subset: count}`` dict, or one count for each of ``TRAIN_SUBSETS + TEST_SUBSETS``. ``seconds``: per-sequence length, one value or a (min, max) range
    (default: the profile's). ``fps``: one rate, or rates dealt to the files in turn (default 30,
    60, 100, 120). ``kinds``: the sequence kinds dealt in turn (default all of ``KINDS``).
    ``subjects``: subjects per subset (default: the profile's). ``compress``: zip-deflate the npz
    members (about 5x smaller, since hands/jaw/eyes are zeros; ``np.load`` reads both). ``workers``:
    processes that generate and write the clips (each clip has its own seed: any count writes the same files).
    Sequence i of the whole dataset has kind ``kinds[i % len(kinds)]``; the same seed gives the same
    arrays.
    """
    sizes, secs, n_subjects = _resolve_sizes(num_sequences_per_subset, seconds)
    n_subjects = subjects if subjects is not None else n_subjects
    rates = [float(fps)] if np.isscalar(fps) else [float(r) for r in fps]
    kinds = tuple(kinds) if kinds is not None else KINDS
    for k in kinds:
        if k not in KINDS:
            raise ValueError(f"unknown synthetic sequence kind {k!r}; known: {', '.join(KINDS)}")
    body = body if body is not None else MannequinBody()
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    with atomic_path(out_dir) as tmp:
        tmp.mkdir()
        jobs, i_global = [], 0
        for s_idx, subset in enumerate(sizes):
            count = sizes[subset]
            subj_betas = [sample_betas(np.random.default_rng(np.random.SeedSequence([seed, s_idx, 1_000_000 + k])))
                          for k in range(min(n_subjects, max(count, 1)))]
            for i in range(count):
                subj = i % len(subj_betas)
                jobs.append((tmp, subset, [seed, s_idx, i], kinds[i_global % len(kinds)], rates[i_global % len(rates)],
                             subj, subj_betas[subj], secs, compress))
                i_global += 1
        if workers > 1 and len(jobs) > 1:
            with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=get_context("spawn"),
                                     initializer=_start_worker, initargs=(body,)) as pool:
                files = list(pool.map(_worker_job, jobs, chunksize=4))
        else:
            cache = {}
            files = [_write_sequence(*job, body=body, cache=cache) for job in jobs]
        manifest = {
            "generator": "primal.data.synthetic", "synthetic": True,
            "note": "procedural motions so the pipeline runs anywhere; real results need AMASS",
            "seed": int(seed), "subsets": sizes, "train_subsets": [s for s in sizes if s not in TEST_SUBSETS],
            "test_subsets": [s for s in sizes if s in TEST_SUBSETS], "seconds": list(secs),
            "frame_rates": rates, "kinds": list(kinds), "num_files": len(files),
            "total_seconds": float(sum(f["seconds"] for f in files)),
            "files": files,
        }
        (tmp / MANIFEST_NAME).write_text(json.dumps(manifest, indent=1) + "\n")
    manifest["generation_seconds"] = time.perf_counter() - t_start  # not in the file: keep it deterministic
    return manifest
