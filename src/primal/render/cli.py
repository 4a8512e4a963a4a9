"""``primal render motion.(npz|smpl|bvh) out.mp4 [options]``: one motion file to an H.264 video."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

PROG = "primal render"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit status 2
        raise SystemExit(f"{PROG}: error: {message}")


def _arrow(text: str):
    """``joint:vx,vy,vz`` (joint name or index) -> (joint, (vx, vy, vz))."""
    joint, sep, vel = text.rpartition(":")
    try:
        v = [float(x) for x in vel.split(",")]
        if not sep or len(v) != 3:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected JOINT:VX,VY,VZ (e.g. left_wrist:0,0,3)") from None
    return (int(joint) if joint.isdigit() else joint), v


def _xz(text: str):
    try:
        v = [float(x) for x in text.split(",")]
        if len(v) != 2:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected X,Z (a world direction on the floor)") from None
    return v


def parser() -> argparse.ArgumentParser:
    from primal.render.renderer import RenderSettings

    d = RenderSettings()
    p = _Parser(prog=PROG, description="Render a motion file (AMASS npz, generated npz, .smpl, BVH) to an MP4.")
    p.add_argument("motion", type=Path, help="motion file (.npz, .smpl or .bvh)")
    p.add_argument("out", type=Path, help="output video (.mp4)")
    p.add_argument("--width", type=int, default=d.width)
    p.add_argument("--height", type=int, default=d.height)
    p.add_argument("--fps", type=float, default=None, help="output rate (default: the motion's own)")
    p.add_argument("--backend", choices=("egl", "osmesa"), default=d.backend)
    p.add_argument("--mesh", choices=("convex", "wooden", "full"), default=d.mesh,
                   help="mannequin-x mesh: convex (fast) or wooden/full (skinned)")
    p.add_argument("--smplx-model", default=None, help="SMPL-X .npz model file: render the SMPL-X mesh")
    p.add_argument("--arrow", type=_arrow, action="append", default=None, metavar="JOINT:VX,VY,VZ",
                   help="impulse arrow at a joint on the first frame (world m/s); repeatable")
    p.add_argument("--goal", type=_xz, default=None, metavar="X,Z", help="goal direction arrow on the floor")
    p.add_argument("--label", default=None, help="text drawn in the top-left corner")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(argv: list[str]) -> int:
    """Returns the exit status (2 with one line ``primal render: error: ...`` for bad input)."""
    from primal.body import make_body
    from primal.data.errors import MotionFileError
    from primal.data.loading import MOTION_SUFFIXES, load_motion
    from primal.render.gl import RenderBackendError
    from primal.render.renderer import RenderInputError, RenderSettings, render_video

    try:
        args = parser().parse_args(argv)
        if args.motion.suffix.lower() not in MOTION_SUFFIXES:
            raise ValueError(f"{args.motion}: unknown extension {args.motion.suffix!r} "
                             f"(expected {', '.join(MOTION_SUFFIXES)})")
        if args.out.suffix.lower() != ".mp4":
            raise ValueError(f"{args.out}: the output must be an .mp4 file")
        settings = RenderSettings(width=args.width, height=args.height, fps=args.fps, backend=args.backend,
                                  mesh=args.mesh, smplx_model=args.smplx_model).check()
        body = make_body("smplx", args.smplx_model) if args.smplx_model else make_body()
        motion = load_motion(args.motion, body, fps=None)
        path = render_video(motion, args.out, settings, impulse_arrows=args.arrow, goal_direction=args.goal,
                            label=args.label, progress=not args.quiet)
    except SystemExit as e:
        if isinstance(e.code, str):
            print(e.code, file=sys.stderr)
            return 2
        return int(e.code or 0)
    except (MotionFileError, RenderInputError, RenderBackendError, ValueError, FileNotFoundError) as e:
        print(f"{PROG}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted (nothing written)", file=sys.stderr)
        return 130
    print(f"wrote {path}")
    return 0
