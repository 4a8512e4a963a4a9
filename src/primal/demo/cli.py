"""``primal demo [--cfg] [--config-dir DIR] [key=value ...]``: Hydra overrides of conf/demo.yaml."""
from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import torch

from primal.cli import CLIError, hydra_command, initial_state, load_rollout
from primal.cli import compose as compose_config
from primal.motion.layout import FPS
from primal.rollout.goals import GoalError, goal_guidance, initial_heading_deg

PROG = "primal demo"
USAGE = """\
usage: primal demo [--cfg] [--config-dir DIR] [key=value ...]

Serve a live PRIMAL rollout in the browser (viser): the avatar moves on its own; steer it
(speed, direction, facing), kick it (one button per impulse), change K, pause, reset, record.
Options are Hydra overrides of conf/demo.yaml, for example:
  primal demo checkpoint=models/incontext_15f/model.ckpt num_steps=10
  primal demo init.file=clip.npz auto_k=true record=outputs/session.npz
  primal demo host=0.0.0.0 port=8081      (not loopback: prints a warning)
"""


def compose(overrides: Sequence[str] = (), config_dir: str | Path | None = None) -> dict:
    """conf/demo.yaml + Hydra overrides -> a resolved plain dict."""
    return compose_config(overrides, config_dir, "demo")


def init_states(cfg: Mapping, body, n: int, seed: int):
    """``epoch -> (transl (1, n, 3), rotmats (1, n, 22, 3, 3), betas (1, K))``: epoch 0 is ``init``;
    later ones (Reset) a random sequence of the split or a random frame of the file (``reset: random``)."""
    import numpy as np

    from primal.data.bvh import read_joint_map
    from primal.data.errors import MotionFileError
    from primal.data.loading import load_motion
    from primal.data.store import MotionStore

    init = dict(cfg.get("init") or {})
    joint_map = (cfg.get("bvh") or {}).get("joint_map")
    first = initial_state(init, body, n, joint_map)  # validates init (clear errors before the server starts)
    if init.get("file"):
        try:
            names = read_joint_map(joint_map) if joint_map else None
            count = load_motion(Path(init["file"]), body, fps=FPS, joint_map=names).num_frames
        except MotionFileError as e:
            raise CLIError(str(e)) from None
    else:
        count = len(MotionStore(Path(init.get("split") or "data/prepared/test")))
    mode = cfg.get("reset", "random")
    if mode not in ("random", "same"):
        raise CLIError(f"reset must be 'random' or 'same', got {mode!r}")
    nb = getattr(body, "num_betas", 16)

    def tensors(state):
        transl, rotmats = state.init_frames(n)
        return transl, rotmats, torch.from_numpy(state.betas)[:, :nb]

    def init_fn(epoch: int):
        if epoch == 0 or mode == "same":
            return tensors(first)
        rng = np.random.default_rng(seed * 100003 + epoch)
        if init.get("file"):
            pick = {**init, "frame": int(rng.integers(0, max(1, count - n + 1)))}
        else:
            pick = {**init, "split_index": int(rng.integers(0, count)), "frame": 0}
        return tensors(initial_state(pick, body, n, joint_map))

    return init_fn, first


def build(cfg: Mapping):
    """The session of a resolved config (not started). Raises CLIError on bad input."""
    from primal.demo.controls import Settings
    from primal.demo.extensions import load_extension
    from primal.demo.session import DemoSession, is_loopback
    from primal.rollout.factory import torch_device
    from primal.rollout.impulses import impulses_from_mapping

    host = str(cfg.get("host", "127.0.0.1"))
    if not is_loopback(host):
        print(f"{PROG}: warning: serving on {host}, not loopback: anyone who can reach this machine can "
              "open and steer the demo", file=sys.stderr)
    threads = cfg.get("threads", "auto")
    if threads == "auto":
        if str(cfg.get("device", "cpu")) == "cpu":
            torch.set_num_threads(1)
    elif threads is not None:
        torch.set_num_threads(int(threads))
    try:
        device = torch_device(str(cfg.get("device", "cpu")))
    except RuntimeError as e:
        raise CLIError(str(e)) from None
    ckpt = Path(cfg.get("checkpoint") or "")
    if not ckpt.is_file():
        raise CLIError(f"checkpoint {ckpt} not found: pass checkpoint=PATH "
                       "(`dvc repro` trains models/<variant>/model.ckpt)")
    k = cfg.get("num_steps", Settings.num_steps)
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise CLIError(f"num_steps must be a positive integer, got {k!r}")
    rollout = load_rollout(cfg, ckpt, device, num_steps=k)
    if k > rollout.sampler.num_train_timesteps:
        raise CLIError(f"num_steps={k} exceeds the model's {rollout.sampler.num_train_timesteps} diffusion steps")
    try:
        impulses = impulses_from_mapping((cfg.get("control") or {}).get("impulses") or {}, source="control.impulses")
    except ValueError as e:
        raise CLIError(str(e)) from None
    seed = int(cfg.get("seed", 0))
    init_fn, first = init_states(cfg, rollout.body, rollout.required_frames, seed)
    goal = cfg.get("goal") or {}
    direction = goal.get("direction")
    if direction is None:
        transl, rotmats = first.init_frames(rollout.required_frames)
        direction = initial_heading_deg(transl[0], rotmats[0], torch.from_numpy(first.betas[0]), rollout.body)
    settings = Settings(steer=bool(goal.get("steer", Settings.steer)), speed=float(goal.get("speed", Settings.speed)),
                        direction=float(direction), facing=float(direction), num_steps=k,
                        face_movement=bool(goal.get("face_movement", Settings.face_movement)))
    try:
        weights = goal_guidance(goal)
    except GoalError as e:
        raise CLIError(str(e)) from None
    extensions = []
    if cfg.get("adaptor"):
        from primal.models.adapt.checkpoint import read_adaptor_file

        kind, adaptor_cfg = str(cfg["adaptor"]), dict(cfg.get("adaptor_cfg") or {})
        try:
            if Path(kind).suffix == ".pt":  # an adaptor file: its control kind picks the controls
                adaptor_cfg["checkpoint"] = kind
                kind = read_adaptor_file(kind)["control"]
            extensions.append(load_extension(kind, rollout, adaptor_cfg))
        except ValueError as e:  # AdaptorCheckpointError included
            raise CLIError(str(e)) from None
    ahead = cfg.get("ahead", "auto")
    if ahead != "auto" and (isinstance(ahead, bool) or not isinstance(ahead, int) or ahead < 0):
        raise CLIError(f"ahead must be 'auto' or a non-negative integer, got {ahead!r}")
    record = cfg.get("record")
    meta = {"checkpoint": str(ckpt), "runtime": rollout.runtime, "seed": seed, "init_source": first.describe(0),
            "temperature": rollout.sampler.temperature, "temperature_from_t": rollout.sampler.temperature_from_t}
    return DemoSession(rollout, init_fn, impulses, settings, weights, host=host, port=int(cfg.get("port", 8080)),
                       ahead=ahead, auto_k=bool(cfg.get("auto_k", False)), min_k=int(cfg.get("min_k", 2)),
                       seed=seed, follow=bool(cfg.get("follow", True)), record_path=record, record=bool(record),
                       extensions=extensions, meta=meta, replan=bool(cfg.get("replan", True)))


def run(cfg: Mapping) -> int:
    session = build(cfg)
    duration = cfg.get("duration")
    session.start()
    print(f"{PROG}: serving {session.url}  (Ctrl-C to stop)", flush=True)
    try:
        end = math.inf if duration is None else time.monotonic() + float(duration)
        while time.monotonic() < end:
            time.sleep(min(0.5, max(0.0, end - time.monotonic())))
    except KeyboardInterrupt:
        pass
    saved = session.stop()
    if saved is not None:
        print(f"{PROG}: wrote {saved} and {saved.with_suffix('.json')}")
    return 0


def main(argv: Sequence[str]) -> int:
    """``primal demo ...``; returns the exit status."""
    return hydra_command(argv, PROG, USAGE, "demo", run, interrupted="stopped")
