"""The ``primal`` console script: ``primal generate [--cfg] [--config-dir DIR] [key=value ...]``.

``generate`` rolls out a trained checkpoint from an initial state (two frames of a motion file, or
of a sequence of the prepared test split), optionally with an impulse and speed / direction goals
(classifier-based guidance), prints the timing of every segment and a summary, and writes an
AMASS-layout SMPL-X N npz (:mod:`primal.io.export`) plus a ``.json`` with the resolved config and
the timing next to it. Options are Hydra overrides of ``conf/generate.yaml``.

Where Hydra lives: the library (``primal.rollout``, ``primal.io``, ...) is Hydra-free (DESIGN).
This module is the one application layer inside the package: :func:`compose` uses Hydra's
compose API (imported lazily, only there) to turn ``conf/generate.yaml`` + overrides into a plain
dict, and everything else (:func:`generate`) takes that plain mapping, so it can be called from
Python, tests or a pipeline stage without Hydra. The compose API (not ``@hydra.main``) keeps the
CLI free of Hydra's run directories and logging setup. The config directory is ``--config-dir``,
else ``$PRIMAL_CONFIG_DIR``, else ``./conf`` when it holds ``generate.yaml``, else the ``conf/``
of the checkout this package was installed from (editable install).

Errors a user can cause (missing checkpoint or store, unknown impulse, bad motion file, bad
option) are reported as one line ``primal generate: error: ...`` with exit status 2.
"""
from __future__ import annotations

import importlib
import json
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

USAGE = """\
usage: primal generate [--cfg] [--config-dir DIR] [key=value ...]

Generate motion with a trained PRIMAL model and write an AMASS-layout SMPL-X npz.
Options are Hydra overrides of conf/generate.yaml, for example:
  primal generate num_frames=450 num_steps=10 seed=1 out=outputs/walk.npz
  primal generate init.file=clip.npz init.frame=30 betas=random
  primal generate impulse=left_kick
  primal generate goal.speed=1.5 goal.direction=90
  primal generate 'goal.schedule=[{frame: 0, speed: 1, direction: 0}, {frame: 120, direction: 90}]'
  --cfg             print the resolved config and exit
  --config-dir DIR  where generate.yaml lives (default: ./conf or the checkout's conf/)
"""
PROG = "primal generate"
FPS = 30.0
BETAS_SEED_OFFSET = 7919  # random betas use their own stream: torch.Generator(seed + 7919)


class CLIError(Exception):
    """A user-facing error: printed as one line, exit status 2."""


# --- configuration ---------------------------------------------------------------------------
def find_config_dir(explicit: str | None = None) -> Path:
    """The directory holding ``generate.yaml`` (see the module docstring for the search order)."""
    candidates = [explicit, os.environ.get("PRIMAL_CONFIG_DIR"), "conf",
                  Path(__file__).resolve().parents[2] / "conf"]
    for c in candidates:
        if c and (Path(c) / "generate.yaml").is_file():
            return Path(c).resolve()
    if explicit:
        raise CLIError(f"{explicit}: no generate.yaml in this config directory")
    raise CLIError("cannot find conf/generate.yaml: run from the repository root or pass --config-dir DIR")


def compose(overrides: Sequence[str] = (), config_dir: str | Path | None = None) -> dict:
    """conf/generate.yaml + Hydra overrides -> a resolved plain dict (the only Hydra use here)."""
    from hydra import compose as hydra_compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    cdir = find_config_dir(str(config_dir) if config_dir is not None else None)
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(cdir), version_base="1.3"):
            cfg = hydra_compose("generate", overrides=list(overrides))
        return OmegaConf.to_container(cfg, resolve=True)
    except (HydraException, OmegaConfBaseException) as e:
        raise CLIError(" ".join(str(e).split())) from None


def to_yaml(cfg: Mapping) -> str:
    from omegaconf import OmegaConf

    return OmegaConf.to_yaml(OmegaConf.create(dict(cfg)))


# --- inputs ----------------------------------------------------------------------------------
@dataclass
class InitialState:
    transl: torch.Tensor   # (n, 3) Y-up world; n = the rollout's required_frames (2 for PRIMAL)
    rotmats: torch.Tensor  # (n, 22, 3, 3) root in the world, body local
    betas: torch.Tensor    # (16,)
    source: str            # human-readable origin


def initial_state(init: Mapping, body, num: int = 2) -> InitialState:
    """``num`` consecutive 30 fps frames (2 for PRIMAL: the seed and its velocity) from ``init.frame``
    on: of ``init.file`` (any supported reader) or of a sequence of a prepared store split."""
    from primal.body.rotations import aa_to_mat
    from primal.data.errors import MotionFileError
    from primal.data.loading import load_motion
    from primal.data.readers import NUM_BETAS
    from primal.data.store import MotionStore

    frame = init.get("frame", 0)
    if not isinstance(frame, int) or isinstance(frame, bool) or frame < 0:
        raise CLIError(f"init.frame must be a non-negative integer, got {frame!r}")
    if init.get("file"):
        path = Path(init["file"])
        try:
            m = load_motion(path, body, fps=FPS)
        except MotionFileError as e:
            raise CLIError(str(e)) from None
        transl, aa = m.transl, np.concatenate([m.root_orient[:, None], m.body_pose], 1)
        betas, source, length = m.betas, f"{path} frames {frame}-{frame + num - 1}", m.num_frames
    else:
        split = Path(init.get("split") or "data/prepared/test")
        try:
            store = MotionStore(split)
        except FileNotFoundError as e:
            raise CLIError(str(e)) from None
        i = init.get("split_index", 0)
        if not isinstance(i, int) or isinstance(i, bool) or not 0 <= i < len(store):
            raise CLIError(f"init.split_index={i!r}: {split} has {len(store)} sequences (0..{len(store) - 1})")
        seq = store.sequence(i)
        transl, aa, betas = seq["transl"], seq["pose"], seq["betas"]
        length = len(transl)
        source = f"{split}[{i}] ({seq['name']}) frames {frame}-{frame + num - 1}"
    if frame + num > length:
        raise CLIError(f"init.frame={frame}: the initial state needs frames {frame}..{frame + num - 1}, "
                       f"but {source.split(' frames')[0]} has {length} frames at 30 fps")
    b = np.zeros(NUM_BETAS, np.float32)
    src_b = np.asarray(betas, np.float32).reshape(-1)[:NUM_BETAS]
    b[: src_b.size] = src_b
    return InitialState(transl=torch.from_numpy(np.array(transl[frame:frame + num], np.float32)),
                        rotmats=aa_to_mat(torch.from_numpy(np.array(aa[frame:frame + num], np.float32))),
                        betas=torch.from_numpy(b), source=source)


def resolve_impulse(name, impulses: Mapping | None):
    """``None`` or the named impulse of ``control.impulses`` (clear error listing the known ones)."""
    from primal.rollout.impulses import impulses_from_mapping

    if name in (None, "", "null", "none"):
        return None
    try:
        known = impulses_from_mapping(impulses or {}, source="control.impulses")
    except ValueError as e:
        raise CLIError(str(e)) from None
    if name not in known:
        raise CLIError(f"unknown impulse {name!r}; known impulses: {', '.join(sorted(known)) or 'none'} "
                       "(defined in conf/control/impulses.yaml)")
    return known[name]


def yaw_direction(deg: float) -> torch.Tensor:
    """World unit vector of a yaw about +y in degrees: 0 -> +z, 90 -> +x."""
    a = math.radians(float(deg))
    return torch.tensor([math.sin(a), 0.0, math.cos(a)])


def _number(v, what: str):
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CLIError(f"{what} must be a number or null, got {v!r}")
    return float(v)


GOAL_KEYS = ("speed", "direction", "turn", "facing")


def guidance_schedule(goal: Mapping, heading_deg: float) -> Callable | None:
    """``goal`` config -> a rollout guidance schedule ``(segment, start_frame) -> GuidanceTarget | None``.

    ``heading_deg``: the initial facing (world yaw), the movement direction when only a speed is set.
    Directions: ``direction`` and ``facing`` are absolute world yaws about +Y (0 = world +z, 90 = world
    +x); ``turn`` is relative to the initial facing (+90 = the body's left, -90 = its right) and
    replaces ``direction`` (giving both is an error).
    """
    from primal.rollout.guidance import GuidanceTarget

    schedule = goal.get("schedule") or []
    if not isinstance(schedule, Sequence) or isinstance(schedule, (str, bytes)):
        raise CLIError(f"goal.schedule must be a list of {{frame, speed, direction, facing}}, got {schedule!r}")
    entries = []
    for k, e in enumerate(schedule):
        if not isinstance(e, Mapping) or "frame" not in e:
            raise CLIError(f"goal.schedule[{k}] must be a mapping with a 'frame' key, got {e!r}")
        extra = set(e) - {"frame", *GOAL_KEYS}
        if extra:
            raise CLIError(f"goal.schedule[{k}]: unknown keys {sorted(extra)} (use frame, {', '.join(GOAL_KEYS)})")
        f = e["frame"]
        if isinstance(f, bool) or not isinstance(f, int) or f < 0:
            raise CLIError(f"goal.schedule[{k}].frame must be a non-negative integer, got {f!r}")
        entries.append((f, {key: _number(e[key], f"goal.schedule[{k}].{key}") for key in GOAL_KEYS if key in e}))
    entries.sort(key=lambda fe: fe[0])
    base = {key: _number(goal.get(key), f"goal.{key}") for key in GOAL_KEYS}
    if all(v is None for v in base.values()) and not any(any(v is not None for v in e.values()) for _, e in entries):
        return None
    face_movement = bool(goal.get("face_movement", True))
    w_move, w_facing = float(goal.get("w_move", 50.0)), float(goal.get("w_facing", 25.0))
    horizontal = bool(goal.get("horizontal", False))
    mode = str(goal.get("mode", "projection"))
    if mode not in ("gradient", "projection"):
        raise CLIError(f"goal.mode must be 'gradient' (docs/control.md, the release) or 'projection', got {mode!r}")
    cache: dict[tuple, GuidanceTarget | None] = {}

    def target_at(start: int) -> dict:
        vals = dict(base)
        for f, e in entries:
            if f <= start:
                vals = {**base, **e}
        return vals

    def schedule_fn(index: int, start: int):
        v = target_at(start)
        key = tuple(v[k] for k in GOAL_KEYS)
        if key not in cache:
            speed, direction, turn, facing = key
            if turn is not None and direction is not None:
                raise CLIError("goal.direction (absolute world yaw) and goal.turn (relative to the initial facing) "
                               "are exclusive: give one")
            if turn is not None:
                direction = heading_deg + turn
            move_dir = direction if direction is not None else heading_deg
            velocity = None if speed is None else speed * yaw_direction(move_dir)
            if facing is None and face_movement and direction is not None:
                facing = direction
            face = None if facing is None else yaw_direction(facing)
            cache[key] = None if velocity is None and face is None else GuidanceTarget(
                velocity=velocity, facing=face, w_move=w_move, w_facing=w_facing, horizontal=horizontal, mode=mode)
        return cache[key]

    return schedule_fn


def initial_heading_deg(state: InitialState, body) -> float:
    """World yaw (degrees, 0 = +z) of the first seed's facing (hips -> canonical z axis)."""
    from primal.motion.canonical import canonical_frame

    with torch.no_grad():
        betas = state.betas[None, : getattr(body, "num_betas", state.betas.shape[-1])]
        j = body.joints_from_rotmats(betas, state.transl[-2:-1], state.rotmats[-2:-1])  # (1, 22, 3)
        z = canonical_frame(j[0]).rot[:, 2]
    return math.degrees(math.atan2(float(z[0]), float(z[2])))


# --- the command -----------------------------------------------------------------------------
@dataclass
class GenerateOutput:
    paths: list[Path]
    transl: torch.Tensor      # (B, F, 3) Y-up world, as generated
    rotations: torch.Tensor   # (B, F, 22, 3, 3)
    joints: torch.Tensor      # (B, F, 22, 3)
    betas: torch.Tensor       # (B, 16)
    timing: dict = field(default_factory=dict)


def _out_paths(out: str | Path, n: int) -> list[Path]:
    out = Path(out)
    if n == 1:
        return [out]
    return [out.with_name(f"{out.stem}_{i:03d}{out.suffix}") for i in range(n)]


def _check_int(cfg: Mapping, key: str, lo: int, hi: int | None = None) -> int:
    v = cfg.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in {lo}..{hi}"
        raise CLIError(f"{key} must be an integer {rng}, got {v!r}")
    return v


def generate(cfg: Mapping, out=None) -> GenerateOutput:
    """Run ``primal generate`` from a plain config mapping (see conf/generate.yaml); returns the
    generated arrays, the written paths and the timing. ``out``: text stream for the report."""
    from tqdm import tqdm

    from primal.data.readers import NUM_BETAS
    from primal.io.export import write_amass_npz
    from primal.io_utils import write_json
    from primal.rollout.factory import load_generator, torch_device

    out = out or sys.stdout
    say = lambda s: tqdm.write(s, file=out)  # noqa: E731  (keeps the bar intact)
    num_frames = _check_int(cfg, "num_frames", 1)
    num_samples = _check_int(cfg, "num_samples", 1)
    num_steps = _check_int(cfg, "num_steps", 1, 1000)
    seed = _check_int(cfg, "seed", 0)
    threads = cfg.get("threads", "auto")
    if threads == "auto":  # batch 1 on a CPU: one thread is faster than two (benchmarks/rollout.py)
        if num_samples == 1 and str(cfg.get("device", "cpu")) == "cpu":
            torch.set_num_threads(1)
    elif threads is not None:
        torch.set_num_threads(_check_int(cfg, "threads", 1))
    try:
        device = torch_device(str(cfg.get("device", "cpu")))
    except RuntimeError as e:
        raise CLIError(str(e)) from None
    impulse = resolve_impulse(cfg.get("impulse"), (cfg.get("control") or {}).get("impulses"))
    ckpt = Path(cfg.get("checkpoint") or "")
    if not ckpt.is_file():
        raise CLIError(f"checkpoint {ckpt} not found: train it with `dvc repro` (stage pretrain@incontext_15f) "
                       "or pass checkpoint=PATH")
    pp = cfg.get("postprocess") or {}
    try:
        rollout = load_generator(str(ckpt), str(device), num_steps=num_steps, ema=bool(cfg.get("ema", True)),
                                 spacing=str(cfg.get("spacing", "trailing")),
                                 reproject=bool(pp.get("reproject", True)), snap=bool(pp.get("snap", True)),
                                 inertialize=bool(pp.get("inertialize", True)))
    except ValueError as e:  # bad spacing / num_steps > T
        raise CLIError(f"{ckpt}: {e}") from None
    T = rollout.sampler.num_train_timesteps
    if num_steps > T:
        raise CLIError(f"num_steps={num_steps} exceeds the model's {T} diffusion steps")
    body = rollout.body
    n_init = int(getattr(rollout, "required_frames", 2))
    state = initial_state(cfg.get("init") or {}, body, n_init)
    b = num_samples
    betas_mode = cfg.get("betas")
    if betas_mode in (None, "init", "null"):
        betas = state.betas.expand(b, NUM_BETAS).clone()
    elif betas_mode == "random":
        betas = torch.randn(b, NUM_BETAS, generator=torch.Generator().manual_seed(seed + BETAS_SEED_OFFSET))
    else:
        raise CLIError(f"betas must be null (the initial state's) or 'random', got {betas_mode!r}")
    schedule = guidance_schedule(cfg.get("goal") or {}, initial_heading_deg(state, body))

    init_transl = state.transl.expand(b, n_init, 3).to(device)
    init_rot = state.rotmats.expand(b, n_init, 22, 3, 3).contiguous().to(device)
    generator = torch.Generator().manual_seed(seed)
    transl = torch.empty(b, num_frames, 3)
    rot = torch.empty(b, num_frames, 22, 3, 3)
    joints = torch.empty(b, num_frames, 22, 3)
    nseg = rollout.num_segments(num_frames)
    say(f"{PROG}: {ckpt} | init {state.source} | {num_frames} frames, {nseg} segments of "
        f"{rollout.frames_per_segment}, K={num_steps}, batch {b}, device {device}"
        + (f" | impulse {impulse.name}" if impulse is not None else "") + (" | guidance on" if schedule else ""))
    totals = {"canonicalize_s": 0.0, "denoise_s": 0.0, "postprocess_s": 0.0}
    per_segment = []
    t_start = time.perf_counter()
    bar = tqdm(total=num_frames, unit="frame", desc="generate", disable=not cfg.get("progress", True),
               file=sys.stderr, dynamic_ncols=True, leave=False)
    try:
        with torch.inference_mode():
            # the body model reads its first num_betas betas (the file keeps all 16)
            model_betas = betas[:, : getattr(body, "num_betas", NUM_BETAS)].to(device)
            for seg in rollout.segments(init_transl, init_rot, model_betas, num_frames, generator=generator,
                                        impulse=impulse, guidance_schedule=schedule):
                sl = slice(seg.start, seg.start + seg.num_frames)
                transl[:, sl], rot[:, sl], joints[:, sl] = seg.transl.cpu(), seg.rotations.cpu(), seg.joints.cpu()
                tm = seg.timing
                totals["canonicalize_s"] += tm.canonicalize
                totals["denoise_s"] += tm.denoise
                totals["postprocess_s"] += tm.postprocess
                per_segment.append({"segment": seg.index, "start": seg.start, "frames": seg.num_frames,
                                    "canonicalize_s": tm.canonicalize, "denoise_s": tm.denoise,
                                    "postprocess_s": tm.postprocess, "total_s": tm.total})
                bar.update(seg.num_frames)
                if cfg.get("print_segments", True):
                    rt = (seg.num_frames / FPS) / max(tm.total, 1e-12)
                    say(f"segment {seg.index + 1:3d}/{nseg} frames {seg.start:4d}-{seg.start + seg.num_frames - 1:4d}: "
                        f"canonicalize {tm.canonicalize * 1e3:7.1f} ms | denoise {tm.denoise * 1e3:8.1f} ms | "
                        f"post-process {tm.postprocess * 1e3:6.1f} ms | total {tm.total * 1e3:8.1f} ms ({rt:.2f}x real time)")
    finally:
        bar.close()
    wall = time.perf_counter() - t_start
    compute = sum(totals.values())
    timing = {**totals, "total_s": compute, "wall_s": wall, "segments": nseg, "frames": num_frames,
              "batch": b, "frames_per_s": b * num_frames / max(compute, 1e-12),
              "x_real_time": (num_frames / FPS) / max(compute, 1e-12), "per_segment": per_segment}
    say(f"done: {b} x {num_frames} frames in {compute:.2f} s (canonicalize {totals['canonicalize_s']:.2f} s, "
        f"denoise {totals['denoise_s']:.2f} s, post-process {totals['postprocess_s']:.2f} s): "
        f"{timing['frames_per_s']:.1f} frames/s, {timing['x_real_time']:.2f}x real time per sequence")

    paths = _out_paths(cfg.get("out") or "outputs/generated.npz", b)
    settings = {k: cfg.get(k) for k in ("checkpoint", "ema", "seed", "num_frames", "num_steps", "spacing",
                                         "init", "betas", "postprocess", "impulse", "goal", "device")}
    for i, path in enumerate(paths):
        meta = {"generator": "primal generate", "sample": i, "settings": settings, "init_source": state.source,
                "timing": {k: v for k, v in timing.items() if k != "per_segment"}}
        write_amass_npz(path, transl[i], rot[i], betas[i], body, joints=joints[i], fps=FPS, meta=meta)
    motion = motion_summary(joints)
    m0 = motion[0]
    say(f"motion (sample 0, from frame {m0['from_frame']}): {m0['mean_speed_m_per_s']:.2f} m/s towards "
        f"{m0['heading_deg']:.0f} deg, ASR {m0['asr']:.3f}, ANCR {m0['ancr']:.3f}")
    report = {"config": {k: v for k, v in cfg.items() if k != "control"}, "impulse": impulse.name if impulse else None,
              "init_source": state.source, "outputs": [str(p) for p in paths], "timing": timing, "motion": motion}
    write_json(paths[0].with_name(Path(cfg.get("out") or "generated.npz").stem + ".json"), report)
    say(f"wrote {', '.join(str(p) for p in paths)}")
    return GenerateOutput(paths=paths, transl=transl, rotations=rot, joints=joints, betas=betas, timing=timing)


def motion_summary(joints: torch.Tensor, start_frame: int = 30) -> list[dict[str, Any]]:
    """Per generated sequence (joints (B, T, 22, 3), world, Y-up): the mean horizontal pelvis
    velocity (x, z) and speed in m/s from ``start_frame`` on (from 0 when shorter), the heading
    of that velocity in degrees (0 = +z, 90 = +x, as ``goal.direction``), ASR, ANCR and the lowest
    joint height, so a user can check what an impulse or a goal did without opening the file."""
    from primal.eval.metrics import MetricConfig, ancr, asr

    s = start_frame if joints.shape[1] >= start_frame + 2 else 0
    pelvis = joints[:, s:, 0]
    v = (pelvis[:, -1] - pelvis[:, 0])[:, [0, 2]] * FPS / max(pelvis.shape[1] - 1, 1)
    cfg = MetricConfig()
    skate, ground = asr(joints, cfg).values, ancr(joints, cfg).values
    return [{"from_frame": s, "mean_velocity_xz_m_per_s": [float(v[i, 0]), float(v[i, 1])],
             "mean_speed_m_per_s": float(v[i].norm()),
             "heading_deg": float(math.degrees(math.atan2(float(v[i, 0]), float(v[i, 1]))) % 360.0),
             "asr": float(skate[i]), "ancr": float(ground[i]),
             "lowest_joint_m": float(joints[i, ..., 1].min())} for i in range(joints.shape[0])]


# --- entry point -----------------------------------------------------------------------------
def _parse(argv: list[str]) -> tuple[bool, bool, str | None, list[str]]:
    show_help = print_cfg = False
    config_dir = None
    overrides = []
    it = iter(argv)
    for a in it:
        if a in ("-h", "--help"):
            show_help = True
        elif a in ("--cfg", "--print-config"):
            print_cfg = True
        elif a == "--config-dir":
            config_dir = next(it, None)
            if config_dir is None:
                raise CLIError("--config-dir needs a directory")
        elif a.startswith("--config-dir="):
            config_dir = a.split("=", 1)[1]
        elif a.startswith("-"):
            raise CLIError(f"unknown option {a!r} (options are Hydra overrides key=value; see --help)")
        else:
            overrides.append(a)
    return show_help, print_cfg, config_dir, overrides


def generate_main(rest: list[str]) -> int:
    """``primal generate ...``; returns the exit status."""
    try:
        show_help, print_cfg, config_dir, overrides = _parse(rest)
        if show_help:
            print(USAGE)
            print("defaults (conf/generate.yaml):")
            cfg = compose([], config_dir)
            cfg.pop("control", None)
            print(to_yaml(cfg), end="")
            return 0
        cfg = compose(overrides, config_dir)
        if print_cfg:
            print(to_yaml(cfg), end="")
            return 0
        generate(cfg)
        return 0
    except CLIError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted (nothing written)", file=sys.stderr)
        return 130


# command name -> "module:function" taking the remaining argv and returning the exit status;
# each command's module is imported only when it runs
COMMANDS = {
    "generate": "primal.cli:generate_main",
    "demo": "primal.demo.cli:main",
}


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``primal``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE, end="")
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    if command not in COMMANDS:
        print(f"primal: unknown command {command!r} (known: {', '.join(COMMANDS)})\n\n{USAGE}", end="",
              file=sys.stderr)
        return 2
    module, func = COMMANDS[command].split(":")
    return getattr(importlib.import_module(module), func)(rest)


if __name__ == "__main__":
    sys.exit(main())
