"""Scoring a perceptual study: answer files -> BPR per baseline with a 95 % Wilson interval.

An answer file (downloaded from the study page) is a JSON object::

    {"format": "motion-study-answers/1", "page_version": "1", "participant": "p-3f9a",
     "manifest_sha256": "<sha256 of the set's manifest.json>",
     "answers": [{"pair": "pair007", "choice": "A", "response_ms": 5310}, ...]}

Every file is checked before anything is counted: malformed JSON or fields, a set that is not
one of those given (wrong checksum), a pair the set does not hold, a pair answered twice, or a
participant who already answered the same set raise :class:`AnswersError` naming the file.
BPR of a baseline = the share of its pairs' answers that prefer the baseline (the paper's
"baseline preference rate"; 50 % = indistinguishable from ours).
"""
from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from primal.study.sets import KEY_FORMAT, LABELS, SET_FORMAT

ANSWERS_FORMAT = "motion-study-answers/1"
PAGE_VERSIONS = ("1",)           # page versions whose answers this scorer reads
Z95 = 1.959963984540054          # the normal quantile of a two-sided 95 % interval


class AnswersError(ValueError):
    """A bad answer file or study set: the message is one line naming the file and the reason."""


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float | None, float | None]:
    """Wilson score interval of a proportion k / n (None, None when n = 0)."""
    if n <= 0:
        return None, None
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass
class StudySet:
    """A set's manifest (and its checksum) with its key."""

    root: Path
    manifest: dict[str, Any]
    checksum: str
    key: dict[str, Any]

    @property
    def protocol(self) -> str:
        return str(self.manifest["protocol"])

    @property
    def pair_ids(self) -> set[str]:
        return {p["id"] for p in self.manifest["pairs"]}


def _read_json(path: Path, what: str) -> tuple[bytes, Any]:
    try:
        data = path.read_bytes()
    except OSError as err:
        raise AnswersError(f"{path}: cannot read {what} ({err.strerror or err})") from None
    try:
        return data, json.loads(data)
    except (UnicodeDecodeError, ValueError) as err:
        raise AnswersError(f"{path}: {what} is not valid JSON ({str(err).splitlines()[0]})") from None


def load_set(set_dir: str | Path, key_path: str | Path | None = None) -> StudySet:
    """A set folder's ``manifest.json`` and its key (default ``<set>/../keys/<protocol>.json``)."""
    root = Path(set_dir)
    mpath = root / "manifest.json"
    data, manifest = _read_json(mpath, "the study manifest")
    if (not isinstance(manifest, dict) or manifest.get("format") != SET_FORMAT
            or not isinstance(manifest.get("pairs"), list)):
        raise AnswersError(f"{mpath}: not a study manifest (format {SET_FORMAT!r} with a list of pairs expected)")
    checksum = hashlib.sha256(data).hexdigest()
    kpath = Path(key_path) if key_path else root.parent / "keys" / f"{manifest.get('protocol')}.json"
    _, key = _read_json(kpath, "the study key")
    if not isinstance(key, dict) or key.get("format") != KEY_FORMAT or not isinstance(key.get("pairs"), dict):
        raise AnswersError(f"{kpath}: not a study key (format {KEY_FORMAT!r} expected)")
    if key.get("manifest_sha256") != checksum:
        raise AnswersError(f"{kpath}: the key belongs to another version of {mpath} (re-run the videos stage)")
    ids = {p.get("id") for p in manifest["pairs"] if isinstance(p, dict)}
    if ids != set(key["pairs"]):
        raise AnswersError(f"{kpath}: the key's pairs are not the manifest's")
    return StudySet(root, manifest, checksum, key)


@dataclass
class AnswerFile:
    path: Path
    participant: str
    checksum: str
    page_version: str
    answers: list[dict[str, Any]]
    protocol: str | None = None     # as the page wrote it (only for messages)


def read_answers(path: str | Path) -> AnswerFile:
    """One answer file, checked field by field (see the module docstring)."""
    path = Path(path)
    _, obj = _read_json(path, "the answer file")

    def bad(reason: str):
        raise AnswersError(f"{path}: {reason}")

    if not isinstance(obj, dict):
        bad("not an answer file (a JSON object expected)")
    if obj.get("format") != ANSWERS_FORMAT:
        bad(f"not an answer file (format {obj.get('format')!r}, expected {ANSWERS_FORMAT!r})")
    version = obj.get("page_version")
    if version not in PAGE_VERSIONS:
        bad(f"page version {version!r} is not one this scorer reads ({', '.join(PAGE_VERSIONS)})")
    pid, checksum, answers = obj.get("participant"), obj.get("manifest_sha256"), obj.get("answers")
    if not isinstance(pid, str) or not pid.strip() or len(pid) > 200:
        bad("missing or invalid participant id")
    if not isinstance(checksum, str) or len(checksum) != 64:
        bad("missing or invalid manifest_sha256")
    if not isinstance(answers, list) or not answers:
        bad("no answers (a non-empty list `answers` expected)")
    seen = set()
    for i, a in enumerate(answers):
        if not isinstance(a, dict) or not isinstance(a.get("pair"), str):
            bad(f"answer {i} is malformed (an object with a string `pair` expected)")
        if a.get("choice") not in LABELS:
            bad(f"answer {i} (pair {a['pair']}): choice {a.get('choice')!r} is not one of {', '.join(LABELS)}")
        ms = a.get("response_ms")
        if isinstance(ms, bool) or not isinstance(ms, (int, float)) or not math.isfinite(ms) or ms < 0:
            bad(f"answer {i} (pair {a['pair']}): response_ms {ms!r} is not a time in milliseconds")
        if a["pair"] in seen:
            bad(f"pair {a['pair']} is answered twice")
        seen.add(a["pair"])
    protocol = obj.get("protocol")
    return AnswerFile(path, pid.strip(), checksum, str(version), answers,
                      protocol if isinstance(protocol, str) else None)


def answer_paths(items: Iterable[str | Path]) -> list[Path]:
    """Files as given; a folder stands for its ``*.json`` files (an empty folder: none)."""
    out: list[Path] = []
    for item in items:
        p = Path(item)
        out += sorted(p.glob("*.json")) if p.is_dir() else [p]
    return out


def score_answers(paths: Sequence[str | Path], sets: Sequence[StudySet]) -> dict[str, Any]:
    """Check every answer file against ``sets`` and count: {protocol: summary} (see docs/study.md).

    Raises :class:`AnswersError` at the first bad file; nothing is counted before all are checked."""
    by_checksum = {s.checksum: s for s in sets}
    known = ", ".join(f"{s.protocol} {s.checksum[:12]}" for s in sets) or "none"
    files: list[tuple[AnswerFile, StudySet]] = []
    participants: dict[tuple[str, str], Path] = {}
    given: set[Path] = set()
    for path in paths:
        if Path(path).resolve() in given:
            raise AnswersError(f"{path}: the same answer file is given twice")
        given.add(Path(path).resolve())
        f = read_answers(path)
        s = by_checksum.get(f.checksum)
        if s is None:
            same = [t for t in sets if t.protocol == f.protocol]
            hint = (f"; the {f.protocol} set was re-rendered since these answers were collected: score them "
                    f"against that version, or move them out of the answers folder" if same else "")
            raise AnswersError(f"{f.path}: answers for another study set (manifest sha256 {f.checksum[:12]}; "
                               f"the sets given: {known}){hint}")
        unknown = [a["pair"] for a in f.answers if a["pair"] not in s.pair_ids]
        if unknown:
            raise AnswersError(f"{f.path}: pair {unknown[0]} is not in the {s.protocol} set {s.root}")
        first = participants.setdefault((s.checksum, f.participant), f.path)
        if first != f.path:
            raise AnswersError(f"{f.path}: participant {f.participant!r} already answered this set in {first}")
        files.append((f, s))
    return {s.protocol: _summary(s, [f for f, t in files if t is s]) for s in sets}


def _summary(s: StudySet, files: Sequence[AnswerFile]) -> dict[str, Any]:
    key = s.key
    per: dict[str, dict[str, Any]] = {b: {"prefer_baseline": 0, "answers": 0, "participants": set()}
                                      for b in key.get("baselines", [])}
    times = []
    for f in files:
        for a in f.answers:
            k = key["pairs"][a["pair"]]
            c = per.setdefault(k["baseline"], {"prefer_baseline": 0, "answers": 0, "participants": set()})
            c["answers"] += 1
            c["prefer_baseline"] += int(k[a["choice"]] == k["baseline"])
            c["participants"].add(f.participant)
            times.append(float(a["response_ms"]))
    baselines = {}
    for b, c in per.items():
        n, k = c["answers"], c["prefer_baseline"]
        lo, hi = wilson_interval(k, n)
        baselines[b] = {"bpr": k / n if n else None, "ci95": [lo, hi], "prefer_baseline": k, "answers": n,
                        "participants": len(c["participants"]),
                        "pairs": sum(v["baseline"] == b for v in key["pairs"].values())}
    times.sort()
    return {"set": str(s.root), "manifest_sha256": s.checksum, "ours": key.get("ours"),
            "participants": len(files), "answers": sum(len(f.answers) for f in files),
            "files": [str(f.path) for f in files],
            "median_response_ms": times[len(times) // 2] if times else None, "baselines": baselines,
            "interval": "95 % Wilson score interval", "reason": None if files else "no answers"}


def bpr_percent(summary: Mapping[str, Any] | None, baseline: str) -> float | None:
    """A baseline's BPR in percent from one protocol's summary, or None without answers."""
    b = ((summary or {}).get("baselines") or {}).get(baseline) or {}
    return None if b.get("bpr") is None else 100.0 * float(b["bpr"])
