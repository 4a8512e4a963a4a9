"""``primal study score``: answer files of the study page -> BPR per baseline (docs/study.md).

    primal study score answers/*.json --set reports/study/realism [--set reports/study/impulses] \
        [--key reports/study/keys/realism.json ...] [--out reports/study/bpr.json]

A folder among the answers stands for its ``*.json`` files; an empty one means "no answers".
Every file is checked first; a bad one stops the run with one line naming it, and nothing is written.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from primal.io_utils import write_json
from primal.study.scoring import AnswersError, answer_paths, load_set, score_answers


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="primal study", description="Perceptual studies (docs/study.md).")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("score", help="score answer files against study sets -> BPR per baseline")
    s.add_argument("answers", nargs="*", help="answer files (.json) or folders of them")
    s.add_argument("--set", dest="sets", action="append", required=True, metavar="DIR",
                   help="a study set folder (its manifest.json); repeat for several sets")
    s.add_argument("--key", dest="keys", action="append", default=[], metavar="FILE",
                   help="the key of the --set at the same position (default <set>/../keys/<protocol>.json)")
    s.add_argument("--out", help="write the scores as JSON here (atomically)")
    return p


def format_scores(scores: dict) -> str:
    lines = []
    for protocol, s in scores.items():
        lines.append(f"{protocol}: {s['participants']} participants, {s['answers']} answers"
                     + (f" ({s['reason']})" if s["reason"] else ""))
        for b, v in s["baselines"].items():
            if v["bpr"] is None:
                lines.append(f"  {b:16s} BPR —   (no answers; {v['pairs']} pairs)")
            else:
                lo, hi = v["ci95"]
                lines.append(f"  {b:16s} BPR {100 * v['bpr']:5.1f} %  95 % CI [{100 * lo:.1f}, {100 * hi:.1f}]  "
                             f"{v['prefer_baseline']}/{v['answers']} answers, {v['participants']} participants")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    if len(args.keys) > len(args.sets):
        print("primal study score: more --key than --set", file=sys.stderr)
        return 2
    try:
        keys = args.keys + [None] * (len(args.sets) - len(args.keys))
        sets = [load_set(d, k) for d, k in zip(args.sets, keys)]
        if len({s.protocol for s in sets}) < len(sets):
            raise AnswersError("two --set folders hold the same protocol: score them separately")
        scores = score_answers(answer_paths(args.answers), sets)
    except AnswersError as err:
        print(f"primal study score: {err}", file=sys.stderr)
        return 1
    if args.out:
        write_json(args.out, scores)
    print(format_scores(scores))
    return 0
