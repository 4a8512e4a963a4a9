"""Do two report trees agree? Every number of every ``*.json`` report, leaf by leaf, within a
tolerance: byte-identical on the same machine, within ``rtol`` / ``atol`` across machines
(docs/pipeline.md#reproducibility).

    python -m primal.report.reproduction reports /path/to/fresh-clone/reports            # within tolerance
    python -m primal.report.reproduction reports /path/to/fresh-clone/reports --exact    # same machine
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

RTOL = 0.05   # across machines: training differs from about the 7th digit of the loss, tables by a few %
ATOL = 0.005  # rates near zero (ASR, shares): an absolute floor
SKIP_KEYS = ("_s", "seconds", "wall_time", "time_s", "duration")  # timings never reproduce


@dataclass(frozen=True)
class Deviation:
    file: str
    key: str
    ours: object
    theirs: object

    @property
    def relative(self) -> float:
        if isinstance(self.ours, (int, float)) and isinstance(self.theirs, (int, float)):
            return abs(self.ours - self.theirs) / max(abs(self.ours), abs(self.theirs), 1e-12)
        return math.inf


def leaves(value, prefix: str = ""):
    """(dotted key, value) of every scalar in a JSON value."""
    if isinstance(value, dict):
        for k, v in value.items():
            yield from leaves(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from leaves(v, f"{prefix}[{i}]")
    else:
        yield prefix, value


def is_timing(key: str) -> bool:
    last = key.rsplit(".", 1)[-1]
    return any(last.endswith(s) for s in SKIP_KEYS)


def close(a, b, rtol: float, atol: float) -> bool:
    if isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, (int, float)) or not isinstance(b, (int, float)):
        return a == b
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= atol + rtol * max(abs(a), abs(b))


def compare(ours: Path, theirs: Path, rtol: float = RTOL, atol: float = ATOL) -> tuple[list[Deviation], list[str]]:
    """The leaves of ``ours/**/*.json`` that ``theirs`` does not match, and the files it lacks."""
    deviations, missing = [], []
    for path in sorted(Path(ours).rglob("*.json")):
        rel = path.relative_to(ours).as_posix()
        other = Path(theirs) / rel
        if not other.is_file():
            missing.append(rel)
            continue
        a, b = dict(leaves(json.loads(path.read_text()))), dict(leaves(json.loads(other.read_text())))
        for key in sorted(set(a) | set(b)):
            if is_timing(key):
                continue
            if key not in a or key not in b or not close(a[key], b[key], rtol, atol):
                deviations.append(Deviation(rel, key, a.get(key), b.get(key)))
    return deviations, missing


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("ours", type=Path, help="a reports/ folder (e.g. the committed one)")
    parser.add_argument("theirs", type=Path, help="the reports/ folder to check against it")
    parser.add_argument("--rtol", type=float, default=RTOL)
    parser.add_argument("--atol", type=float, default=ATOL)
    parser.add_argument("--exact", action="store_true", help="no tolerance (the same machine)")
    args = parser.parse_args(argv)
    for p in (args.ours, args.theirs):
        if not p.is_dir():
            parser.error(f"{p}: not a folder")
    rtol, atol = (0.0, 0.0) if args.exact else (args.rtol, args.atol)
    deviations, missing = compare(args.ours, args.theirs, rtol, atol)
    for rel in missing:
        print(f"{rel}: missing in {args.theirs}")
    for d in sorted(deviations, key=lambda d: -d.relative)[:40]:
        print(f"{d.file}: {d.key}: {d.ours!r} vs {d.theirs!r}")
    verdict = "agree" if not deviations and not missing else "differ"
    print(f"{args.ours} and {args.theirs} {verdict} (rtol {rtol:g}, atol {atol:g}): "
          f"{len(deviations)} numbers outside, {len(missing)} files missing")
    return 0 if verdict == "agree" else 1


if __name__ == "__main__":
    sys.exit(main())
