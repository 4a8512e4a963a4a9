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
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import torch

from primal.motion.layout import FPS

USAGE = """\
usage: primal generate [--cfg] [--config-dir DIR] [key=value ...]

Generate motion with a trained PRIMAL model and write an AMASS-layout SMPL-X npz.
Options are Hydra overrides of conf/generate.yaml, for example:
  primal generate num_frames=450 num_steps=10 seed=1 out=outputs/walk.npz
  primal generate init.file=clip.npz init.frame=30 betas=random
  primal generate impulse=left_kick
  primal generate goal.speed=1.5 goal.direction=90
  primal generate 'goal.schedule=[{frame: 0, speed: 1, direction: 0}, {frame: 120, direction: 90}]'
  primal generate adaptor=models/adapt/controlnet_action/adaptor.pt action=kick cfg_scale=1.5
  primal generate adaptor=models/adapt/controlnet_target/adaptor.pt 'target=[2.0, 3.0]'
  --cfg             print the resolved config and exit
  --config-dir DIR  where generate.yaml lives (default: ./conf or the checkout's conf/)
"""
PROG = "primal generate"
BETAS_SEED_OFFSET = 7919  # random betas use their own stream: torch.Generator(seed + 7919)


class CLIError(Exception):
    """A user-facing error: printed as one line, exit status 2."""


# --- configuration ---------------------------------------------------------------------------
def find_config_dir(explicit: str | None = None, config_name: str = "generate") -> Path:
    """The directory holding ``<config_name>.yaml`` (see the module docstring for the search order)."""
    candidates = [explicit, os.environ.get("PRIMAL_CONFIG_DIR"), "conf",
                  Path(__file__).resolve().parents[2] / "conf"]
    for c in candidates:
        if c and (Path(c) / f"{config_name}.yaml").is_file():
            return Path(c).resolve()
    if explicit:
        raise CLIError(f"{explicit}: no {config_name}.yaml in this config directory")
    raise CLIError(f"cannot find conf/{config_name}.yaml: run from the repository root or pass --config-dir DIR")


def compose(overrides: Sequence[str] = (), config_dir: str | Path | None = None,
            config_name: str = "generate") -> dict:
    """conf/<config_name>.yaml + Hydra overrides -> a resolved plain dict (the only Hydra use here)."""
    from hydra import compose as hydra_compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    cdir = find_config_dir(str(config_dir) if config_dir is not None else None, config_name)
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(cdir), version_base="1.3"):
            cfg = hydra_compose(config_name, overrides=list(overrides))
        return OmegaConf.to_container(cfg, resolve=True)
    except (HydraException, OmegaConfBaseException) as e:
        raise CLIError(" ".join(str(e).split())) from None


def to_yaml(cfg: Mapping) -> str:
    from omegaconf import OmegaConf

    return OmegaConf.to_yaml(OmegaConf.create(dict(cfg)))


# --- inputs ----------------------------------------------------------------------------------
def initial_state(init: Mapping, body, num: int = 2, joint_map: str | None = None):
    """``num`` consecutive 30 fps frames (2 for PRIMAL: the seed and its velocity) from ``init.frame``
    on, of ``init.file`` (any supported reader; a BVH of another skeleton through the ``joint_map``
    file, ``bvh.joint_map``) or of sequence ``init.split_index`` of a prepared split ->
    :class:`primal.data.initial_states.InitialStates` of one chunk."""
    from primal.data.bvh import read_joint_map
    from primal.data.errors import MotionFileError
    from primal.data.initial_states import InitialStateError, initial_state_from_file, initial_state_from_store
    from primal.data.store import MotionStore

    frame = init.get("frame", 0)
    try:
        if init.get("file"):
            names = read_joint_map(joint_map) if joint_map else None
            return initial_state_from_file(Path(init["file"]), body, frame, num, names)
        return initial_state_from_store(MotionStore(Path(init.get("split") or "data/prepared/test")),
                                        init.get("split_index", 0), frame, num)
    except InitialStateError as e:
        key = "init.frame" if e.what == "start" else "init.split_index"
        raise CLIError(f"{key}={init.get(key.split('.')[1], 0)!r}: {e}") from None
    except (MotionFileError, FileNotFoundError) as e:
        raise CLIError(str(e)) from None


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


@dataclass
class GenerateOutput:
    paths: list[Path]
    transl: torch.Tensor      # (B, F, 3) Y-up world, as generated
    rotations: torch.Tensor   # (B, F, 22, 3, 3)
    joints: torch.Tensor      # (B, F, 22, 3)
    betas: torch.Tensor       # (B, 16)
    timing: dict = field(default_factory=dict)
    motion: list = field(default_factory=list)   # per sample: primal.eval.summary.motion_summary
    report: Path | None = None                   # the .json report


def _out_paths(out: str | Path, n: int) -> list[Path]:
    out = Path(out)
    if n == 1:
        return [out]
    return [out.with_name(f"{out.stem}_{i:03d}{out.suffix}") for i in range(n)]


def adaptor_control(cfg: Mapping, checkpoint: Path, device: str, frames_per_segment: int):
    """The rollout conditioner of ``cfg.adaptor`` (action / target / cfg_scale), or None without one."""
    if not cfg.get("adaptor"):
        for key in ("action", "target", "cfg_scale"):
            if cfg.get(key) is not None:
                raise CLIError(f"{key}= needs adaptor=<adaptor.pt> (an adaptor trained by pipelines/adapt.py)")
        return None
    from primal.models.adapt.checkpoint import load_adaptor
    from primal.models.adapt.conditioners import adaptor_conditioner

    try:
        adaptor, payload = load_adaptor(cfg["adaptor"], base_checkpoint=checkpoint, map_location=device,
                                        runtime=str(cfg.get("runtime") or "torch"))
        return adaptor_conditioner(adaptor, payload, cfg.get("action"), cfg.get("target"), cfg.get("cfg_scale"),
                                   frames_per_segment)
    except ValueError as e:  # AdaptorCheckpointError included
        raise CLIError(f"adaptor: {' '.join(str(e).split())}") from None


def load_rollout(cfg: Mapping, checkpoint: Path, device, **sampler):
    """The rollout of ``checkpoint`` as ``cfg`` says: its sampler keys (the fields of
    :class:`primal.diffusion.settings.SamplerSettings` at its top level, then ``sampler`` overrides),
    ``ema``, ``runtime`` (torch | onnx | onnx-int8) and its ``postprocess`` block
    (:class:`primal.rollout.generator.RolloutConfig` fields), each passed whole. Bad values -> CLIError."""
    from primal.diffusion.settings import SamplerSettings
    from primal.rollout.factory import load_generator

    try:
        return load_generator(str(checkpoint), str(device), SamplerSettings.pick(cfg, **sampler),
                              ema=bool(cfg.get("ema", True)), runtime=str(cfg.get("runtime") or "torch"),
                              **(cfg.get("postprocess") or {}))
    except (ValueError, RuntimeError) as e:  # bad spacing / temperature / num_steps > T / postprocess key / runtime
        raise CLIError(f"{checkpoint}: {e}") from None


def _check_int(cfg: Mapping, key: str, lo: int, hi: int | None = None) -> int:
    v = cfg.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in {lo}..{hi}"
        raise CLIError(f"{key} must be an integer {rng}, got {v!r}")
    return v


def generate(cfg: Mapping, out=None) -> GenerateOutput:
    """Run ``primal generate`` from a plain config mapping (see conf/generate.yaml); returns the
    generated arrays, the written paths and the timing. ``out``: text stream for the report.
    With ``tracking.enabled`` the run is an MLflow run (config, timing, motion summary, report)."""
    from primal.tracking import tracked_run

    track = dict(cfg.get("tracking") or {})
    exp = str(track.get("experiment") or "primal")
    with tracked_run(str(track.get("uri") or "sqlite:///mlflow.db"), exp, f"{exp}/generate",
                     params={k: v for k, v in cfg.items() if k not in ("control", "tracking")},
                     tags={"primal.stage": "generate"}, enabled=bool(track.get("enabled", False))) as run:
        result = _generate(cfg, out)
        m0 = result.motion[0]
        run.log_metrics({"x_real_time": result.timing["x_real_time"], "frames_per_s": result.timing["frames_per_s"],
                         "speed_m_per_s": m0["mean_speed_m_per_s"], "asr": m0["asr"], "ancr": m0["ancr"]})
        run.log_artifact(result.report)
    return result


def _generate(cfg: Mapping, out=None) -> GenerateOutput:
    from tqdm import tqdm

    from primal.body.skeleton import NUM_BETAS
    from primal.eval.summary import motion_summary
    from primal.io.export import write_amass_npz
    from primal.io_utils import write_json
    from primal.rollout.factory import torch_device
    from primal.rollout.goals import GoalError, guidance_schedule, initial_heading_deg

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
        raise CLIError(f"checkpoint {ckpt} not found: pass checkpoint=PATH "
                       "(`dvc repro` trains models/<variant>/model.ckpt)")
    rollout = load_rollout(cfg, ckpt, device)
    T = rollout.sampler.num_train_timesteps
    if num_steps > T:
        raise CLIError(f"num_steps={num_steps} exceeds the model's {T} diffusion steps")
    body = rollout.body
    n_init = int(getattr(rollout, "required_frames", 2))
    state = initial_state(cfg.get("init") or {}, body, n_init, (cfg.get("bvh") or {}).get("joint_map"))
    source = state.describe(0)
    init_transl, init_rot = state.init_frames(n_init)  # (1, n, 3), (1, n, 22, 3, 3)
    b = num_samples
    betas_mode = cfg.get("betas")
    if betas_mode in (None, "init", "null"):
        betas = torch.from_numpy(state.betas[0]).expand(b, NUM_BETAS).clone()
    elif betas_mode == "random":
        betas = torch.randn(b, NUM_BETAS, generator=torch.Generator().manual_seed(seed + BETAS_SEED_OFFSET))
    else:
        raise CLIError(f"betas must be null (the initial state's) or 'random', got {betas_mode!r}")
    try:
        schedule = guidance_schedule(cfg.get("goal") or {},
                                     initial_heading_deg(init_transl[0], init_rot[0], torch.from_numpy(state.betas[0]), body))
    except GoalError as e:
        raise CLIError(str(e)) from None
    conditioner = adaptor_control(cfg, ckpt, str(device), rollout.frames_per_segment)

    init_transl = init_transl.expand(b, n_init, 3).to(device)
    init_rot = init_rot.expand(b, n_init, 22, 3, 3).contiguous().to(device)
    nseg = rollout.num_segments(num_frames)
    say(f"{PROG}: {ckpt} | init {source} | {num_frames} frames, {nseg} segments of "
        f"{rollout.frames_per_segment}, K={num_steps}, batch {b}, device {device}, runtime {rollout.runtime}"
        + (f" | impulse {impulse.name}" if impulse is not None else "") + (" | guidance on" if schedule else "")
        + (f" | adaptor {cfg['adaptor']}" if conditioner is not None else ""))
    bar = tqdm(total=num_frames, unit="frame", desc="generate", disable=not cfg.get("progress", True),
               file=sys.stderr, dynamic_ncols=True, leave=False)

    def report_segment(seg) -> None:
        bar.update(seg.num_frames)
        if cfg.get("print_segments", True):
            tm = seg.timing
            rt = (seg.num_frames / FPS) / max(tm.total, 1e-12)
            say(f"segment {seg.index + 1:3d}/{nseg} frames {seg.start:4d}-{seg.start + seg.num_frames - 1:4d}: "
                f"canonicalize {tm.canonicalize * 1e3:7.1f} ms | denoise {tm.denoise * 1e3:8.1f} ms | "
                f"post-process {tm.postprocess * 1e3:6.1f} ms | total {tm.total * 1e3:8.1f} ms ({rt:.2f}x real time)")

    t_start = time.perf_counter()
    try:
        with torch.inference_mode():
            # the body model reads its first num_betas betas (the file keeps all 16)
            model_betas = betas[:, : getattr(body, "num_betas", NUM_BETAS)].to(device)
            res = rollout.generate(init_transl, init_rot, model_betas, num_frames, torch.Generator().manual_seed(seed),
                                   impulse=impulse, guidance_schedule=schedule, conditioner=conditioner,
                                   on_segment=report_segment)
    except GoalError as e:
        raise CLIError(str(e)) from None
    finally:
        bar.close()
    transl, rot, joints = res.transl.cpu(), res.rotations.cpu(), res.joints.cpu()
    compute = res.timing["total_s"]
    timing = {**res.timing, "wall_s": time.perf_counter() - t_start, "batch": b,
              "frames_per_s": b * num_frames / max(compute, 1e-12),
              "x_real_time": (num_frames / FPS) / max(compute, 1e-12)}
    say(f"done: {b} x {num_frames} frames in {compute:.2f} s (canonicalize {timing['canonicalize_s']:.2f} s, "
        f"denoise {timing['denoise_s']:.2f} s, post-process {timing['postprocess_s']:.2f} s): "
        f"{timing['frames_per_s']:.1f} frames/s, {timing['x_real_time']:.2f}x real time per sequence")

    paths = _out_paths(cfg.get("out") or "outputs/generated.npz", b)
    settings = {k: cfg.get(k) for k in ("checkpoint", "ema", "runtime", "seed", "num_frames", "num_steps", "spacing",
                                         "temperature", "temperature_from_t", "init", "betas", "postprocess",
                                         "impulse", "goal", "device", "adaptor", "action", "target", "cfg_scale")}
    for i, path in enumerate(paths):
        meta = {"generator": "primal generate", "sample": i, "settings": settings, "init_source": source,
                "timing": {k: v for k, v in timing.items() if k != "per_segment"}}
        write_amass_npz(path, transl[i], rot[i], betas[i], body, joints=joints[i], fps=FPS, meta=meta)
    motion = motion_summary(joints)
    m0 = motion[0]
    say(f"motion (sample 0, from frame {m0['from_frame']}): {m0['mean_speed_m_per_s']:.2f} m/s towards "
        f"{m0['heading_deg']:.0f} deg, ASR {m0['asr']:.3f}, ANCR {m0['ancr']:.3f}")
    report = {"config": {k: v for k, v in cfg.items() if k not in ("control", "tracking")}, "impulse": impulse.name if impulse else None,
              "init_source": source, "outputs": [str(p) for p in paths], "timing": timing, "motion": motion}
    report_path = paths[0].with_name(Path(cfg.get("out") or "generated.npz").stem + ".json")
    write_json(report_path, report)
    say(f"wrote {', '.join(str(p) for p in paths)}")
    return GenerateOutput(paths=paths, transl=transl, rotations=rot, joints=joints, betas=betas, timing=timing,
                          motion=motion, report=report_path)


# --- entry point -----------------------------------------------------------------------------
def parse_options(argv: list[str]) -> tuple[bool, bool, str | None, list[str]]:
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


def hydra_command(argv: Sequence[str], prog: str, usage: str, config_name: str,
                  action: Callable[[dict], int], interrupted: str = "interrupted (nothing written)") -> int:
    """A command whose options are Hydra overrides of ``conf/<config_name>.yaml`` (--help, --cfg,
    --config-dir); ``action`` runs on the resolved config. User errors: one line, exit status 2."""
    try:
        show_help, print_cfg, config_dir, overrides = parse_options(list(argv))
        if show_help:
            print(usage)
            print(f"defaults (conf/{config_name}.yaml):")
            cfg = compose([], config_dir, config_name)
            cfg.pop("control", None)
            print(to_yaml(cfg), end="")
            return 0
        cfg = compose(overrides, config_dir, config_name)
        if print_cfg:
            print(to_yaml(cfg), end="")
            return 0
        return action(cfg)
    except CLIError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: {interrupted}", file=sys.stderr)
        return 130


def generate_main(rest: list[str]) -> int:
    """``primal generate ...``; returns the exit status."""
    def action(cfg: dict) -> int:
        generate(cfg)
        return 0

    return hydra_command(rest, PROG, USAGE, "generate", action)


# command name -> "module:function" taking the remaining argv and returning the exit status;
# each command's module is imported only when it runs
TOP_USAGE = """\
usage: primal <command> [options]   (primal <command> --help for its options)

commands:
  generate   roll out a trained model (impulses, goals) into an AMASS-layout npz
  render     render any motion file into an H.264 MP4
  export     export a motion as BVH, Meshcapade .smpl or glTF (.glb)
  study      score perceptual-study answers into BPR (primal study score ...)
  demo       the live browser demo (a viser page on 127.0.0.1)
"""
COMMANDS = {
    "generate": "primal.cli:generate_main",
    "render": "primal.render.cli:main",
    "export": "primal.io.export_cli:main",
    "study": "primal.study.cli:main",
    "demo": "primal.demo.cli:main",
}


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``primal``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(TOP_USAGE, end="")
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    if command not in COMMANDS:
        print(f"primal: unknown command {command!r} (known: {', '.join(COMMANDS)})\n\n{TOP_USAGE}", end="",
              file=sys.stderr)
        return 2
    module, func = COMMANDS[command].split(":")
    return getattr(importlib.import_module(module), func)(rest)


if __name__ == "__main__":
    sys.exit(main())
