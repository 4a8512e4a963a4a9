"""What the file commands (``primal render``, ``primal export``) share: a one-line-error argument
parser, reading the input motion, and turning every user error into one line and exit status 2."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path


def parser(prog: str, description: str) -> argparse.ArgumentParser:
    """An argument parser whose errors are one line ``<prog>: error: ...`` (exit status 2)."""

    class OneLine(argparse.ArgumentParser):
        def error(self, message: str):
            raise SystemExit(f"{prog}: error: {message}")

    return OneLine(prog=prog, description=description)


def add_input_options(p: argparse.ArgumentParser) -> None:
    """The input options every file command shares: the body model and the BVH joint map."""
    p.add_argument("--smplx-model", default=None,
                   help="SMPL-X .npz model file: its skeleton for the Z-up conversion, the BVH offsets and the mesh")
    p.add_argument("--joint-map", type=Path, default=None,
                   help="BVH input of a skeleton that is not CMU, Mixamo, 100STYLE or LAFAN1: a YAML map "
                        "'BVH joint name: SMPL-X joint name' of the 22 body joints (docs/data.md#bvh)")


def input_motion(path: Path, smplx_model: str | None = None, fps: float | None = None,
                 joint_map: Path | None = None):
    """(motion, body) of any readable motion file (resampled to ``fps`` when given; a BVH through the
    ``joint_map`` file when given); the body is the SMPL-X model of ``smplx_model`` or the mannequin."""
    from primal.body import make_body
    from primal.data.bvh import read_joint_map
    from primal.data.loading import MOTION_SUFFIXES, load_motion

    if path.suffix.lower() not in MOTION_SUFFIXES:
        raise ValueError(f"{path}: unknown extension {path.suffix!r} (expected {', '.join(MOTION_SUFFIXES)})")
    body = make_body("smplx", smplx_model) if smplx_model else make_body()
    names = read_joint_map(joint_map) if joint_map else None
    return load_motion(path, body, fps=fps, joint_map=names), body


def run(prog: str, action: Callable[[], str], errors: tuple[type[BaseException], ...] = ()) -> int:
    """Run ``action`` (which returns the line to print on success); bad input -> one line, status 2."""
    from primal.data.errors import MotionFileError

    try:
        message = action()
    except SystemExit as e:  # argparse: --help (code 0) or a usage error (our one line)
        if isinstance(e.code, str):
            print(e.code, file=sys.stderr)
            return 2
        return int(e.code or 0)
    except (MotionFileError, ValueError, FileNotFoundError, *errors) as e:
        print(f"{prog}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted (nothing written)", file=sys.stderr)
        return 130
    print(message)
    return 0
