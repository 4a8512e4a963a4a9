"""A perceptual-study set: side-by-side videos of pairs, the manifest the page loads, the key apart.

Layout written by :func:`build_study_set` (docs/study.md)::

    <set>/index.html, study.js, study.css    the study page (copied from primal/study/page/)
    <set>/manifest.json                       pairs: id, video, sha256, labels, initial state, seed
    <set>/manifest.js                         the same manifest as a script (file:// blocks fetch())
    <set>/<pair id>.mp4                       one side-by-side video per pair, labelled "A" | "B"
    <key file>                                which model is A and B in every pair (never in <set>)

Nothing in ``<set>`` names a method: pair ids are a seeded permutation of the pairs (so neither
their order nor their numbers follow the baselines), and the left/right order is drawn per
baseline with exactly half (+-1) of its pairs showing ours on the left. The sha256 of
``manifest.json`` identifies the set: answers carry it and the key records it.
"""
from __future__ import annotations

import hashlib
import json
import shutil
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from primal.data.clip import Motion
from primal.io_utils import atomic_path, file_sha256, write_json

PAGE_VERSION = "1"                      # the page's answer format; study.js states the same
SET_FORMAT = "motion-study-set/1"
KEY_FORMAT = "motion-study-key/1"
PAGE_DIR = Path(__file__).with_name("page")
PAGE_FILES = ("index.html", "study.js", "study.css")
LABELS = ("A", "B")
QUESTION = "Which motion looks more natural?"

PairRenderer = Callable[..., Any]       # render_pair(left, right, out_path, settings, labels=, progress=)


@dataclass
class StudyPair:
    """One comparison: our motion and a baseline's, from the same initial state and seed."""

    baseline: str
    ours: Motion
    theirs: Motion
    initial_state: dict[str, Any]       # JSON-ready: subset, sequence, start (frame)
    seed: int
    condition: dict[str, Any] = field(default_factory=dict)   # e.g. {"impulse": "left_kick"}


def assign_sides(baselines: Sequence[str], seed: int) -> np.ndarray:
    """Per pair, True when ours is on the left (A). For every baseline, ``n // 2`` of its ``n``
    pairs have ours left and ``n // 2`` right; an odd one out goes either way; the order is a
    permutation drawn from a generator seeded by (seed, baseline name)."""
    baselines = [str(b) for b in baselines]
    left = np.zeros(len(baselines), bool)
    for b in dict.fromkeys(baselines):
        where = np.flatnonzero([x == b for x in baselines])
        rng = np.random.default_rng([int(seed), zlib.crc32(b.encode())])
        n = len(where)
        sides = np.r_[np.ones(n // 2, bool), np.zeros(n // 2, bool), rng.random(n % 2) < 0.5]
        left[where] = sides[rng.permutation(n)]
    return left


def pair_ids(n: int, seed: int) -> list[str]:
    """Neutral ids ``pair001``... assigned through a seeded permutation (ids do not follow the input order)."""
    rank = np.random.default_rng([int(seed), zlib.crc32(b"pair ids")]).permutation(n)
    width = max(3, len(str(n)))
    return [f"pair{int(r) + 1:0{width}d}" for r in rank]


def _default_renderer() -> PairRenderer:
    from primal.render import render_pair  # the renderer is optional (extra `render`): import on use

    return render_pair


def copy_page(dest: str | Path) -> None:
    """Copy the study page's static files into ``dest``."""
    for name in PAGE_FILES:
        shutil.copyfile(PAGE_DIR / name, Path(dest) / name)


def manifest_script(manifest_bytes: bytes, checksum: str) -> str:
    """``manifest.js``: the manifest and its checksum as globals (``<script src>`` works from file://)."""
    return (f"// generated with manifest.json: the study page reads these two globals\n"
            f"window.STUDY_MANIFEST = {manifest_bytes.decode()};\n"
            f"window.STUDY_CHECKSUM = \"{checksum}\";\n")


def build_study_set(pairs: Sequence[StudyPair], out_dir: str | Path, key_path: str | Path, protocol: str,
                    ours: str, seed: int = 0, render_pair: PairRenderer | None = None, settings: Any = None,
                    info: Mapping[str, Any] | None = None, key_info: Mapping[str, Any] | None = None,
                    progress: bool = True) -> dict[str, Any]:
    """Render ``pairs`` into the set folder ``out_dir`` and write the key to ``key_path``.

    ``render_pair(left, right, out_path, settings, labels=("A", "B"), progress=...)`` writes one
    side-by-side MP4 (default: :func:`primal.render.render_pair`). ``info``: JSON-ready facts for
    the manifest (profile, data, ...; must not name the methods); ``key_info``: facts for the key
    only (checkpoints, sampler steps). Nothing is written unless every
    video renders: the set folder is swapped in at once. Returns the key."""
    if not pairs:
        raise ValueError(f"{out_dir}: a study set needs at least one pair")
    if any(p.baseline == ours for p in pairs):
        raise ValueError(f"{out_dir}: a pair compares {ours!r} with itself")
    render = render_pair or _default_renderer()
    left = assign_sides([p.baseline for p in pairs], seed)
    ids = pair_ids(len(pairs), seed)
    order = sorted(range(len(pairs)), key=lambda i: ids[i])
    entries, key_pairs = [], {}
    it = tqdm(order, desc=f"study set {protocol}", unit="pair", disable=not progress)
    with atomic_path(out_dir) as tmp:
        tmp.mkdir()
        for i in it:
            p, pid = pairs[i], ids[i]
            a, b = (p.ours, p.theirs) if left[i] else (p.theirs, p.ours)
            video = tmp / f"{pid}.mp4"
            render(a, b, video, settings, labels=LABELS, progress=False)
            entries.append({"id": pid, "video": video.name, "sha256": file_sha256(video), "labels": list(LABELS),
                            "initial_state": dict(p.initial_state), "seed": int(p.seed),
                            "condition": dict(p.condition), "num_frames": int(a.num_frames), "fps": float(a.fps)})
            key_pairs[pid] = {"baseline": p.baseline, "A": ours if left[i] else p.baseline,
                              "B": p.baseline if left[i] else ours}
        manifest = {"format": SET_FORMAT, "page_version": PAGE_VERSION, "protocol": protocol, "question": QUESTION,
                    "labels": list(LABELS), "seed": int(seed), "video": _video_info(settings),
                    "info": dict(info or {}), "pairs": entries}
        data = (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode()
        checksum = hashlib.sha256(data).hexdigest()
        (tmp / "manifest.json").write_bytes(data)
        (tmp / "manifest.js").write_text(manifest_script(data, checksum))
        copy_page(tmp)
        key = {"format": KEY_FORMAT, "protocol": protocol, "manifest_sha256": checksum, "ours": ours,
               "baselines": list(dict.fromkeys(p.baseline for p in pairs)),
               "seed": int(seed), **dict(key_info or {}), "pairs": key_pairs}
        write_json(key_path, key)   # a key whose checksum is not the set's is refused by the scoring
    return key


def _video_info(settings: Any) -> dict[str, Any]:
    """Render settings worth stating in the manifest (size, frame rate, backend, mesh)."""
    out = {}
    for k in ("width", "height", "fps", "backend", "mesh"):
        v = getattr(settings, k, None)
        if v is not None:
            out[k] = v
    return out
