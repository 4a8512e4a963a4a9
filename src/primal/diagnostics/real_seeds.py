"""Real seeds: continuations of real clips the models never saw (``pipelines/real_seeds.py``, not a DVC stage).

    python pipelines/real_seeds.py profile=cpu

The clips (``diagnostics.real_seeds.clips`` under ``clips_dir``, outside the repository: a clone
may lack them, so no DVC stage reads them) seed the fidelity rows that seed from real data
(:func:`primal.diagnostics.rows.seeds_real`: the pipeline's model, each training recipe, each
temperature row; those the committed study measured, its ``fidelity.json``, else those of
``diagnostics.fidelity``) at ``seed_frame``, with the clip's own betas; each
continuation's speed is compared with the clip's own, and ``seed_sweep`` seed frames spread over
the clip (``seed_draws`` noise draws from each) say how often continuations stop, keep the clip's
pace or run away; pooled over the walking clips, ``real_seed_targets`` judges each setting against the targets (``MOVING_TARGET``,
``RUNAWAY_TARGET``, ``JITTER_TARGET``). Writes ``reports/diagnostics/real_seeds/real_seeds.{md,csv,tex,json}``,
``real_seed_targets.{md,csv,tex}`` and ``manifest.json`` (the sha256 of every clip read and every
checkpoint used) at once. Without ``clips_dir`` it says so in one line
and writes nothing.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig

from primal.body.skeleton import JOINT_NAMES
from primal.data.errors import MotionFileError
from primal.data.initial_states import InitialStateError, initial_state_from_motion
from primal.data.loading import load_motion
from primal.diagnostics.context import Context, make_context
from primal.diagnostics.fidelity_tables import span
from primal.diagnostics.measures import (KEEPS_MOVING, PACE, RUNAWAY, STEADY_S, STEADY_TOLERANCE, STOPPED_SPEED, UNSEEN_SHARE,
                                         WALKING_SPEED, WINDOWS_S, fidelity_stats, joint_angles_deg, pace_outcomes,
                                         sequence_speeds, steady_walks, summarize_fidelity, unseen_joints, window_key)
from primal.diagnostics.outputs import write_outputs
from primal.diagnostics.rows import generator, measured, public, seeds_real, settings
from primal.eval.metrics import MetricConfig
from primal.eval.protocols import finite_or_none, traces
from primal.io_utils import file_sha256
from primal.motion.layout import FPS
from primal.report.tables import Table
from primal.stages.common import body_from_cfg, tracked

NARROW_DEG = 10      # the caption lists the joints the training data rotate by less than this (deg)
# the targets over the seed sweep of every walking clip: at least MOVING_TARGET of the continuations
# keep moving, at most RUNAWAY_TARGET run away (above RUNAWAY x the clip's speed), and their pelvis jitter is at
# most JITTER_TARGET x the clip's (the median ratio)
MOVING_TARGET, RUNAWAY_TARGET, JITTER_TARGET = 0.75, 0.10, 2.0
DATA_SETTING = "data: test sequences after 2 s of steady walking"   # the data's own row (:func:`data_targets`)


def _share(x: float) -> str:
    return "half" if x == 0.5 else f"{x:.0%}"


def real_seed_rows(r: DictConfig, clips: Path, body, gen, setting: str, cfg: MetricConfig, seed: int,
                   training_max_deg: np.ndarray, device: str = "cpu") -> list[dict]:
    """Continuations of the clips ``r.clips`` under ``clips`` by one row's rollout ``gen`` (named
    ``setting``): the clip's own speed vs the continuation's (0-2 s, 6-8 s), and the clip's joints
    that rotate beyond anything in the training data (``training_max_deg``)."""
    rows = []
    for name in r.clips:
        path = clips / name
        try:
            m = load_motion(path, body, fps=FPS)
        except (MotionFileError, FileNotFoundError) as err:
            rows.append({"clip": name, "setting": setting, "error": str(err)})
            continue
        t = lambda a: torch.from_numpy(np.asarray(a, np.float32))  # noqa: E731
        betas = torch.zeros(1, int(r.num_betas))
        src = t(m.betas).reshape(-1)[: betas.shape[1]]
        betas[0, : src.numel()] = src
        with torch.no_grad():  # the whole clip's joints, for its own speed
            clip_j = body.joints(betas[:, : body.num_betas], t(m.transl), t(m.root_orient), t(m.body_pose))
        clip_speed = float(traces(clip_j[None].double(), cfg)["speed"][1:].mean())
        clip_jitter = float(fidelity_stats(clip_j[None], cfg)["jitter_pelvis"][0])
        try:  # a clip too short for the model's history frames is an error row, as an unreadable one
            tr, rot = initial_state_from_motion(m, body, int(r.seed_frame), gen.required_frames).init_frames(
                gen.required_frames, device)
            joints = gen.generate(tr, rot, betas.to(device), int(r.num_frames), torch.Generator().manual_seed(seed)).joints.cpu()
            sweep = seed_frame_sweep(gen, m, body, betas, r, cfg, seed, device)
        except InitialStateError as err:
            rows.append({"clip": name, "setting": setting, "error": str(err)})
            continue
        st = summarize_fidelity(fidelity_stats(joints, cfg))
        pose = np.concatenate([np.asarray(m.root_orient)[:, None], np.asarray(m.body_pose)], axis=1)
        v, jit = np.asarray(sweep["speeds"], np.float64), np.asarray(sweep.pop("jitter"), np.float64)
        rows.append({"clip": name, "setting": setting, "clip_frames": int(m.num_frames), "clip_speed": clip_speed,
                     "clip_jitter_pelvis": clip_jitter, "sweep_speeds": v.tolist(),
                     "sweep_jitter_ratios": (jit / clip_jitter).tolist() if clip_jitter > 0 else None, **st,
                     "unseen_joints": unseen_joints(pose, training_max_deg),
                     "keeps_moving": st[window_key(WINDOWS_S[-1])] is not None
                     and st[window_key(WINDOWS_S[-1])] >= KEEPS_MOVING * clip_speed,
                     "sweep_frames": sweep.pop("frames"), **{f"sweep_{k}": v for k, v in
                                                              pace_outcomes(sweep["speeds"], clip_speed).items()}})
    return rows


def seed_frame_sweep(gen, motion, body, betas, r: DictConfig, cfg: MetricConfig, seed: int, device: str = "cpu") -> dict:
    """Continuations of one clip from ``r.seed_sweep`` seed frames spread over it, ``r.seed_draws`` noise draws
    from each (one batch): the seed frames and each continuation's pelvis speed over the last window."""
    n, draws = gen.required_frames, int(r.seed_draws)
    frames = sorted({int(a) for a in np.linspace(2, motion.num_frames - n, int(r.seed_sweep))})
    tr, rot = initial_state_from_motion(motion, body, frames, n).init_frames(n, device)  # one FK of the clip
    tr, rot = tr.repeat_interleave(draws, 0), rot.repeat_interleave(draws, 0)
    joints = gen.generate(tr, rot, betas.to(device).expand(len(frames) * draws, -1), int(r.num_frames),
                          torch.Generator().manual_seed(seed)).joints.cpu()
    st = fidelity_stats(joints, cfg)
    return {"frames": frames, "speeds": st[window_key(WINDOWS_S[-1])], "jitter": st["jitter_pelvis"]}


def sweep_targets(rows: list[dict]) -> list[dict]:
    """Per setting, over the seed sweeps of its walking clips (clip speed >= ``WALKING_SPEED``): the shares of
    continuations that keep moving (>= ``KEEPS_MOVING`` x the clip's speed over the last window) and that run
    away (> ``RUNAWAY`` x), the median of their pelvis jitter over the clip's, and whether each meets its target."""
    out = {}
    for x in rows:
        if "error" in x or x["clip_speed"] < WALKING_SPEED:
            continue
        o = out.setdefault(x["setting"], {"setting": x["setting"], "clips": [], "speeds": [], "ratios": []})
        o["clips"].append(x["clip"])
        o["speeds"] += [v / x["clip_speed"] for v in x["sweep_speeds"] if np.isfinite(v)]
        o["ratios"] += [r for r in (x["sweep_jitter_ratios"] or []) if np.isfinite(r)]
    return [_judged(o, np.asarray(o.pop("speeds")), np.asarray(o.pop("ratios"))) for o in out.values()]


def _judged(row: dict, rel: np.ndarray, ratios: np.ndarray | None) -> dict:
    """``row`` with the shares of its continuations ``rel`` (last-window speed / pace) that keep moving and
    run away, the median of its jitter ``ratios`` (None: not measured), and each against its target."""
    moving = float((rel >= KEEPS_MOVING).mean()) if rel.size else float("nan")
    away = float((rel > RUNAWAY).mean()) if rel.size else float("nan")
    jitter = None if ratios is None else float(np.median(ratios)) if ratios.size else float("nan")
    return {**row, "continuations": int(rel.size), "moving": moving, "runs_away": away, "jitter_ratio": jitter,
            "moving_ok": moving >= MOVING_TARGET, "runs_away_ok": away <= RUNAWAY_TARGET,
            "jitter_ok": None if jitter is None else jitter <= JITTER_TARGET}


def data_targets(joints: list, cfg: MetricConfig) -> dict:
    """The targets' shares of the data itself (:func:`steady_walks` over the sequences ``joints``,
    each (T_i, J, 3)): the bar a model of this corpus meets when it continues a walk as the data does."""
    speeds = sequence_speeds(joints, cfg)
    rel = np.asarray([m[2] for v in speeds for m in steady_walks(v, cfg.fps)], np.float64)
    return _judged({"setting": DATA_SETTING, "clips": []}, rel, None)


def targets_table(targets: list[dict], profile: str, r: DictConfig) -> Table:
    """The seed-sweep targets of every setting (:func:`sweep_targets`)."""
    last = span(WINDOWS_S[-1])
    ok = lambda b: None if b is None else "pass" if b else "fail"  # noqa: E731
    cols = ["Setting", "Walking clips", "Continuations", f"Keep moving ({last} s >= {_share(KEEPS_MOVING)} the clip's)",
            f"Target (>= {MOVING_TARGET:.0%})", f"Run away (> {RUNAWAY:g}x)", f"Target (<= {RUNAWAY_TARGET:.0%})",
            "Pelvis jitter / the clip's (median)", f"Target (<= {JITTER_TARGET:g}x)"]
    body = [[t["setting"], len(t["clips"]) or None, t["continuations"], t["moving"], ok(t["moving_ok"]), t["runs_away"],
             ok(t["runs_away_ok"]), t["jitter_ratio"], ok(t["jitter_ok"])] for t in targets]
    caption = (f"Profile: {profile}; the seed sweeps of real_seeds.md ({r.seed_sweep} seed frames spread over each clip, "
               f"{r.seed_draws} noise draws from each) "
               f"pooled over the walking clips (mean pelvis speed >= {WALKING_SPEED:g} m/s): "
               f"{', '.join(sorted({c for t in targets for c in t['clips']}))}. Each continuation is compared with "
               f"its own clip: its pelvis speed over {last} s against the clip's mean speed, its pelvis jitter over "
               "the whole continuation against the clip's. The data's row: what the test sequences themselves do "
               f"after {STEADY_S:g} s of steady walking (a mean pelvis speed of at least {WALKING_SPEED:g} m/s, every "
               f"third of a second within {STEADY_TOLERANCE:.0%} of it), their speed over the same window after "
               "the moment against that walk's: the bar a model that continues walks as its corpus does would meet.")
    return Table("real_seed_targets", "Real walks continued from every seed frame: the targets",
                 cols, body, ["", "", "", ".0%", "", ".0%", "", ".2f", ""], caption, [])


def seeds_table(rows: list[dict], profile: str, f: DictConfig, r: DictConfig, training_max_deg: np.ndarray) -> Table:
    """The continuations of every clip by every row (``f``: ``diagnostics.fidelity``, ``r``: ``diagnostics.real_seeds``)."""
    a, b = (window_key(w) for w in WINDOWS_S)
    first, last = (span(w) for w in WINDOWS_S)
    narrow = [f"{JOINT_NAMES[j + 1]} {m:.0f}°" for j, m in enumerate(training_max_deg) if m < NARROW_DEG]
    range_note = f" (the training data rotates these joints by at most: {', '.join(narrow)})" if narrow else ""
    cols = ["Clip", "Setting", "Clip speed (m/s)", f"Speed {first} s", f"Speed {last} s", "Jitter pelvis (m/s²)",
            "Jitter feet (m/s²)", "Turn rate (deg/s)", "ASR", f"Keeps moving ({last} s >= {_share(KEEPS_MOVING)} the clip's)",
            "Seed frames swept", "Stopped", "At the clip's pace", "Runs away", "Joints beyond the training range"]
    fm = ["", "", ".2f", ".2f", ".2f", ".1f", ".1f", ".0f", ".3f", "", "", ".2f", ".2f", ".2f", ""]
    body = [[x["clip"], x["setting"], *[None] * 7, x["error"], None, None, None, None, None] if "error" in x else
            [x["clip"], x["setting"], x["clip_speed"], x[a], x[b], x["jitter_pelvis"], x["jitter_feet"], x["turn_rate"], x["asr"],
             "yes" if x["keeps_moving"] else "no", len(x["sweep_frames"]), x["sweep_stopped"], x["sweep_at_pace"],
             x["sweep_runs_away"], ", ".join(x["unseen_joints"]) or "none"] for x in rows]
    caption = (f"Profile: {profile}; K={f.num_steps}; real clips from {r.clips_dir} (never trained on), "
               f"seeded at their frame {r.seed_frame} ({FPS:g} fps), the clip's own betas, {r.num_frames} frames. "
               "Settings: the rows of the fidelity study (fidelity.md) that seed from real data: the pipeline's model "
               "with its sampler, each training recipe (its own model) and each temperature row. "
               f"Sweep: the same from {r.seed_sweep} seed frames spread over each clip ({r.seed_draws} noise draws from "
               "each), the shares of continuations "
               f"that stopped ({last} s below {STOPPED_SPEED:g} m/s), kept the clip's pace ({PACE[0]:g}x-{PACE[1]:g}x its speed) or ran away "
               f"(above {RUNAWAY:g}x); how often rollouts start and stop: transitions.md of the fidelity study; the targets "
               f"over every walking clip: real_seed_targets.md. Joints beyond the training range: those whose "
               f"local rotation exceeds the largest the training data has for that joint in over {_share(UNSEEN_SHARE)} the clip's "
               f"frames{range_note}. "
               "Clip speed: its mean pelvis speed over the whole clip.")
    return Table("real_seeds", "Continuations of real motion the model never saw", cols, body, fm, caption, [])


def manifest(ctx: Context, r: DictConfig, clips: Path, checkpoints: list[Path]) -> dict:
    """What the rows were computed from: the sha256 of every clip read and every checkpoint used."""
    return {"profile": ctx.profile, "clips_dir": str(r.clips_dir),
            "clips": {str(name): file_sha256(clips / name) if (clips / name).is_file() else None for name in r.clips},
            "checkpoints": {ctx.relative(p): file_sha256(p) for p in checkpoints}}


def run(cfg: DictConfig, root: Path) -> None:
    """The real-seed rows of every fidelity row that seeds from real data -> ``diagnostics.real_seeds.out_dir``."""
    f, r = cfg.diagnostics.fidelity, cfg.diagnostics.real_seeds
    clips = (Path(root) / r.clips_dir).resolve()
    if not clips.is_dir():
        print(f"real_seeds: skipped, no clips at {r.clips_dir} ({clips} not found)")
        return
    ctx = make_context(cfg, root)
    training_max = joint_angles_deg(ctx.store("train").pose).max(0)
    body = body_from_cfg(cfg)
    seeds, used = [], []
    with tracked(cfg, "real_seeds") as run_:
        study = ctx.root / f.out_dir / "fidelity.json"  # the rows the committed study measured, else the config's
        committed = study.is_file()
        specs = measured(study, ctx.root) if committed else settings(f, ctx.root / cfg.eval.model_dir)
        print(f"real_seeds: the rows of {ctx.relative(study) if committed else 'diagnostics.fidelity'}", flush=True)
        for spec in filter(seeds_real, specs):
            if not Path(spec["checkpoint"]).is_file():
                print(f"{spec['setting']}: {ctx.relative(spec['checkpoint'])} not found", flush=True)
                continue
            gen = generator(spec, ctx.device, ctx.runtime)
            used.append(spec)
            seeds += real_seed_rows(r, clips, body, gen, spec["setting"], ctx.metric_cfg, ctx.seed, training_max,
                                    ctx.device)
            print(f"{spec['setting']}: {len(r.clips)} clips", flush=True)
        table = seeds_table(seeds, ctx.setting, f, r, training_max)
        test = ctx.store("test")
        targets = [data_targets([test.joints[o:o + n] for o, n in zip(test.offsets, test.lengths)], ctx.metric_cfg),
                   *sweep_targets(seeds)]
        report = finite_or_none({"profile": ctx.profile, "runtime": ctx.runtime, "data": ctx.data, "clips_dir": str(r.clips_dir),
                                 "settings": [public(s, ctx.root) for s in used], "rows": seeds, "seed": ctx.seed,
                                 "targets": targets,
                                 "seed_frame": int(r.seed_frame), "seed_sweep": int(r.seed_sweep),
                                 "seed_draws": int(r.seed_draws),
                                 "num_frames": int(r.num_frames),
                                 "training_max_deg": dict(zip(JOINT_NAMES[1:], map(float, training_max)))})
        out_dir = ctx.root / r.out_dir
        write_outputs(out_dir, run_, "diagnostics/real_seeds", tables=[table, targets_table(targets, ctx.setting, r)],
                      documents={"real_seeds.json": report,
                                 "manifest.json": manifest(ctx, r, clips, [Path(s["checkpoint"]) for s in used])},
                      log=["real_seeds.md", "real_seed_targets.md", "real_seeds.json", "manifest.json"])
    print(f"wrote {out_dir}/real_seeds.md")
