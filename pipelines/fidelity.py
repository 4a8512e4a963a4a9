"""DVC stage `fidelity`: why rollouts lose speed or jitter, one measured cause per row.

    python pipelines/fidelity.py profile=cpu

From the realism protocol's initial states (or ``eval.fidelity.subsets``; test split, random betas,
seed 0), InContext rolls out
``eval.fidelity.num_frames`` frames under one change per row, grouped by cause:

- training recipe (``eval.fidelity.compare_models``): the same network trained on raw states, as
  released, vs the profile's recipe (``train.normalize``: standardised states; docs/state.md);
- training budget: the checkpoints saved during the model's own pretraining (``steps/``, from
  ``train.keep_steps``), EMA vs raw weights;
- sampler: K, the timestep spacing and the temperature (``eval.fidelity.temperatures``: x the noise
  of the early steps, where a segment's branch is chosen; does the start mode come back?);
- post-processing: reprojection, snapping, inertialization (and its velocity term) switched off;
- seed velocity: the next seed's velocity from the predicted channel vs from FK differences;
- exposure: every segment seeded from the real data (teacher forcing) instead of from the model.

Each row gives the pelvis speed over seconds 0-2 and 6-8 against the test chunks', the jitter of
pelvis and feet against the data's, ASR, ANCR and whether the targets hold
(:func:`primal.eval.fidelity.meets_targets`). Real clips (``eval.fidelity.seed_dir``; skipped with
the reason when absent) seed continuations that are compared with the clip's own speed. Writes
``reports/studies/fidelity/fidelity.{md,csv,tex,json}`` and ``speed.png`` at once; logs to MLflow.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from common import ROOT, body_from_cfg, tracked

import numpy as np  # noqa: E402
import torch  # noqa: E402

from primal.data.errors import MotionFileError  # noqa: E402
from primal.data.initial_states import initial_state_from_motion  # noqa: E402
from primal.data.loading import load_motion  # noqa: E402
from primal.data.store import MotionStore  # noqa: E402
from primal.eval.fidelity import (MOVING_SPEED, STILL_SPEED, WINDOWS_S, fidelity_stats, joint_angles_deg,  # noqa: E402
                                  meets_targets, pace_outcomes, pelvis_speed, segment_transitions, skating_breakdown,
                                  still_seed_frames, summarize_fidelity, unseen_joints, window_key)
from primal.eval.metrics import MetricConfig  # noqa: E402
from evaluate import _relative  # noqa: E402
from primal.eval.protocols import finite_or_none, random_betas, select_initial_states, traces  # noqa: E402
from primal.io_utils import atomic_path  # noqa: E402
from primal.motion.layout import FPS  # noqa: E402
from primal.body.rotations import aa_to_mat  # noqa: E402
from primal.body.skeleton import JOINT_NAMES  # noqa: E402
from primal.report.tables import NOT_PAPER, Table, data_label, plot_traces  # noqa: E402
from primal.rollout.factory import load_generator  # noqa: E402


def settings(f: DictConfig, model_dir: Path) -> list[dict]:
    """The study's rows: {group, setting, checkpoint, num_steps, spacing, ema, sampler, overrides, teacher}
    (sampler: the temperature keys of :func:`load_generator`; overrides: :class:`RolloutConfig` fields)."""
    main = model_dir / f.model / "model.ckpt"
    k = int(f.num_steps)
    row = lambda group, name, **kw: {"group": group, "setting": name, "checkpoint": kw.pop("checkpoint", main),  # noqa: E731
                                     "num_steps": kw.pop("num_steps", k), "spacing": kw.pop("spacing", "trailing"),
                                     "ema": kw.pop("ema", True), "teacher": kw.pop("teacher", False),
                                     "sampler": kw.pop("sampler", {}), "overrides": kw}
    rows = [row("pipeline", f"{f.model} as evaluated (K={k})")]
    for name in f.compare_models:
        rows.append(row("training recipe", f"{name}", checkpoint=model_dir / name / "model.ckpt"))
    steps = sorted((model_dir / f.steps_model / "steps").glob("step=*.ckpt"), key=lambda p: int(p.stem.split("=")[1]))
    if f.steps_model == f.model:
        steps = steps[:-1]  # the last one is the evaluated model itself: the pipeline row
    rows += [row("training budget", f"{f.steps_model} after {p.stem.split('=')[1]} steps", checkpoint=p) for p in steps]
    rows.append(row("training budget", "raw weights (no EMA)", ema=False))
    rows += [row("sampler", f"K={s}", num_steps=int(s)) for s in f.sweep_steps if int(s) != k]
    rows.append(row("sampler", f"K={f.spacing_steps}, linspace spacing", num_steps=int(f.spacing_steps),
                    spacing="linspace"))
    for hot in f.temperatures:
        hot = {key: hot[key] for key in ("temperature", "temperature_from_t")}
        rows.append(row("sampler", f"noise x{hot['temperature']:g} on steps t >= {hot['temperature_from_t']} (temperature)",
                        sampler=hot))
    rows += [row("post-processing", f"{name} off", **{name: False}) for name in ("reproject", "snap", "inertialize")]
    rows.append(row("post-processing", "inertialization with its velocity term", inertial_velocity=True))
    rows.append(row("seed velocity", "next seed's velocity from FK differences", seed_velocity="fk"))
    rows.append(row("exposure", "teacher forcing: every segment seeded from the data", teacher=True))
    return rows


def _teacher_forced(gen, states, betas, num_frames: int, generator) -> torch.Tensor:
    """Joints (B, T, 22, 3): segment s starts from the real frames at s x 14 (no self-feeding);
    the seams between segments are breaks (:func:`fidelity_stats`)."""
    per = gen.frames_per_segment
    h = gen.required_frames
    out = []
    for start in range(0, num_frames, per):
        n = min(per, num_frames - start)
        if start + h > states.chunk_frames:
            break
        tr = torch.from_numpy(np.ascontiguousarray(states.transl[:, start:start + h])).float()
        rot = aa_to_mat(torch.from_numpy(np.ascontiguousarray(states.pose[:, start:start + h])).float())
        out.append(gen.generate(tr, rot, betas, n, generator).joints)
    return torch.cat(out, 1)


def _generator(spec: dict):
    """The rollout of one study row: its checkpoint, K, spacing, weights, temperature and overrides."""
    return load_generator(str(spec["checkpoint"]), "cpu", num_steps=spec["num_steps"], ema=spec["ema"],
                          spacing=spec["spacing"], **spec["sampler"], **spec["overrides"])


def _rollout(gen, spec: dict, states, betas, num_frames: int, seed: int, batch: int) -> tuple[torch.Tensor, range | tuple, float, int]:
    """World joints (B, T, 22, 3) of one study row, the frames where the motion restarts, the
    spread of one segment over noise draws (:func:`_spread`) and the frames per segment."""
    spread = _spread(gen, states, betas, seed)
    g = torch.Generator().manual_seed(seed)
    per = gen.frames_per_segment
    if spec["teacher"]:
        return _teacher_forced(gen, states, betas, num_frames, g), range(0, num_frames, per), spread, per
    tr, rot = states.init_frames(gen.required_frames)
    parts = [gen.generate(tr[i:i + batch], rot[i:i + batch], betas[i:i + batch], num_frames, g).joints
             for i in range(0, len(tr), batch)]
    return torch.cat(parts), (), spread, per


def _spread(gen, states, betas, seed: int, draws: int = 8) -> float:
    """Mean spread (m, std over ``draws`` noise draws) of the pelvis at the end of the first segment
    from the same real seed: 0 means the model ignores its noise and returns one (mean) future."""
    tr, rot = states.init_frames(gen.required_frames)
    ends = torch.stack([gen.generate(tr, rot, betas, gen.frames_per_segment,
                                     torch.Generator().manual_seed(seed + d)).joints[:, -1, 0][:, [0, 2]]
                        for d in range(draws)])  # (draws, B, 2)
    return float(ends.std(0).norm(dim=-1).mean())


def _still_seeds(test: MotionStore, joints: list, cfg: MetricConfig, count: int, seed: int) -> dict:
    """Up to ``count`` still moments of the test data (:func:`still_seed_frames`, a seeded random
    pick): their store frame indices, sequences and a summary of what the data did next."""
    speeds = [pelvis_speed(torch.from_numpy(np.asarray(j, np.float64))[None], cfg)[0].numpy() for j in joints]
    found = still_seed_frames(speeds)
    pick = np.random.default_rng(seed).permutation(len(found))[:count]
    seq = np.array([found[k][0] for k in pick], int)
    frame = np.asarray(test.offsets)[seq] + np.array([found[k][1] for k in pick], int)
    after = np.array([found[k][2] for k in pick])
    return {"frame": frame, "sequence": seq, "summary": _speed_summary(after) | {"found": len(found)}}


def _speed_summary(after: np.ndarray) -> dict:
    """Share of segments that start moving and the median / 90th percentile of their mean speeds."""
    if not after.size:
        return {"seeds": 0, "start": None, "median": None, "p90": None}
    return {"seeds": int(after.size), "start": float((after > MOVING_SPEED).mean()),
            "median": float(np.median(after)), "p90": float(np.quantile(after, 0.9))}


def _restarts(gen, test: MotionStore, still: dict, num_betas: int, cfg: MetricConfig, seed: int) -> dict:
    """One segment of the row's model from each still moment of the data (its own betas): does it
    start moving as often as the data does at the same moments?"""
    idx = still["frame"]
    if not idx.size:
        return _speed_summary(np.zeros(0))
    h = gen.required_frames
    frames = idx[:, None] + np.arange(1 - h, 1)[None]  # (S, h): the seed frame last
    tr = torch.from_numpy(np.asarray(test.transl)[frames]).float()
    rot = aa_to_mat(torch.from_numpy(np.asarray(test.pose)[frames]).float())
    betas = torch.zeros(len(idx), num_betas)
    src = torch.from_numpy(np.array(test.betas, np.float32))[still["sequence"], :num_betas]
    betas[:, : src.shape[1]] = src
    joints = gen.generate(tr, rot, betas, gen.frames_per_segment, torch.Generator().manual_seed(seed)).joints  # one segment
    return _speed_summary(pelvis_speed(joints.double(), cfg).mean(1).numpy())


def real_seed_rows(f: DictConfig, body, gen, setting: str, cfg: MetricConfig, seed: int,
                   training_max_deg: np.ndarray) -> tuple[list[dict], str]:
    """Continuations of real clips by one study row's rollout ``gen`` (named ``setting``): the clip's
    own speed vs the continuation's (0-2 s, 6-8 s), and the clip's joints that rotate beyond
    anything in the training data (``training_max_deg``)."""
    root = (ROOT / f.seed_dir).resolve()
    if not root.is_dir():
        return [], f"real seeds skipped: {f.seed_dir} not found"
    rows = []
    for name in f.seed_files:
        path = root / name
        try:
            m = load_motion(path, body, fps=FPS)
        except (MotionFileError, FileNotFoundError) as err:
            rows.append({"clip": name, "setting": setting, "error": str(err)})
            continue
        t = lambda a: torch.from_numpy(np.asarray(a, np.float32))  # noqa: E731
        betas = torch.zeros(1, int(f.num_betas))
        src = t(m.betas).reshape(-1)[: betas.shape[1]]
        betas[0, : src.numel()] = src
        with torch.no_grad():  # the whole clip's joints, for its own speed
            clip_j = body.joints(betas[:, : body.num_betas], t(m.transl), t(m.root_orient), t(m.body_pose))
        clip_speed = float(traces(clip_j[None].double(), cfg)["speed"][1:].mean())
        tr, rot = initial_state_from_motion(m, body, int(f.seed_frame), gen.required_frames).init_frames(
            gen.required_frames)
        joints = gen.generate(tr, rot, betas, int(f.num_frames), torch.Generator().manual_seed(seed)).joints
        st = summarize_fidelity(fidelity_stats(joints, cfg))
        sweep = _seed_frame_sweep(gen, m, body, betas, f, cfg, seed)
        pose = np.concatenate([np.asarray(m.root_orient)[:, None], np.asarray(m.body_pose)], axis=1)
        rows.append({"clip": name, "setting": setting, "clip_frames": int(m.num_frames), "clip_speed": clip_speed, **st,
                     "unseen_joints": unseen_joints(pose, training_max_deg),
                     "keeps_moving": st[window_key(WINDOWS_S[-1])] is not None
                     and st[window_key(WINDOWS_S[-1])] >= 0.5 * clip_speed,
                     "sweep_frames": sweep.pop("frames"), **{f"sweep_{k}": v for k, v in
                                                              pace_outcomes(sweep["speeds"], clip_speed).items()}})
    return rows, ""


def _seed_frame_sweep(gen, motion, body, betas, f: DictConfig, cfg: MetricConfig, seed: int) -> dict:
    """Continuations of one clip from ``f.seed_sweep`` seed frames spread over it (one batch):
    the seed frames and each continuation's pelvis speed over the last window."""
    n = gen.required_frames
    frames = sorted({int(a) for a in np.linspace(2, motion.num_frames - n, int(f.seed_sweep))})
    tr, rot = initial_state_from_motion(motion, body, frames, n).init_frames(n)  # one FK of the clip
    joints = gen.generate(tr, rot, betas.expand(len(frames), -1), int(f.num_frames),
                          torch.Generator().manual_seed(seed)).joints
    return {"frames": frames, "speeds": fidelity_stats(joints, cfg)[window_key(WINDOWS_S[-1])]}


def _fmt(v, spec: str) -> str:
    return "—" if v is None else format(v, spec)


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    e, f = cfg.eval, cfg.eval.fidelity
    torch.manual_seed(int(e.seed))
    metric_cfg = MetricConfig(**OmegaConf.to_container(e.metrics, resolve=True))
    test = MotionStore(ROOT / e.store_dir / "test")
    subsets = OmegaConf.to_container(f.subsets if f.subsets is not None else e.realism.subsets)
    states = select_initial_states(test, subsets, int(f.num_frames), int(e.seed), e.selection)
    betas = random_betas(len(states), int(f.num_betas), float(e.betas_std), int(e.seed))
    ref = summarize_fidelity(fidelity_stats(states.joints[:, : int(f.num_frames)], metric_cfg))
    data_joints = torch.from_numpy(states.joints[:, : int(f.num_frames)]).double()
    rows, curves = [], {"ground_truth": {"speed": traces(data_joints, metric_cfg)["speed"]}}
    skating = {"data": skating_breakdown(data_joints, metric_cfg)}
    test_joints = [test.joints[o:o + n] for o, n in zip(test.offsets, test.lengths)]
    data_transitions = segment_transitions(test_joints, metric_cfg)
    still = _still_seeds(test, test_joints, metric_cfg, int(f.still_seeds), int(e.seed))
    training_max = joint_angles_deg(MotionStore(ROOT / e.store_dir / "train").pose).max(0)
    seeds, seed_note, body = [], "", body_from_cfg(cfg)
    with tracked(cfg, "fidelity") as run:
        for spec in settings(f, ROOT / e.model_dir):
            if not Path(spec["checkpoint"]).is_file():
                rows.append({**_public(spec), "missing": f"{_relative(spec['checkpoint'])} not found"})
                print(f"{spec['setting']}: {rows[-1]['missing']}", flush=True)
                continue
            gen = _generator(spec)
            joints, breaks, spread, per = _rollout(gen, spec, states, betas, int(f.num_frames), int(e.seed),
                                                   int(e.batch_size))
            s = {**summarize_fidelity(fidelity_stats(joints, metric_cfg, breaks=breaks), ref), "spread_m": spread}
            ok = meets_targets(s, ref)
            rows.append({**_public(spec), **s, "targets": ok,
                         "transitions": segment_transitions(joints, metric_cfg, per)})
            if spec["group"] in ("pipeline", "training recipe") or spec["sampler"]:  # + restarts, real seeds
                rows[-1]["restarts"] = _restarts(gen, test, still, int(f.num_betas), metric_cfg, int(e.seed))
                curves[spec["setting"]] = {"speed": traces(joints, metric_cfg)["speed"]}
                found, seed_note = real_seed_rows(f, body, gen, spec["setting"], metric_cfg,
                                                  int(e.seed), training_max)
                seeds += found
            if spec["group"] == "pipeline":
                skating["model"] = skating_breakdown(joints, metric_cfg, per)
            print(f"{spec['group']:22s} {spec['setting']:48s} speed 6-8 s {_fmt(s[window_key(WINDOWS_S[-1])], '.2f')} "
                  f"(x{_fmt(s['speed_ratio'], '.2f')}), jitter feet x{_fmt(s['jitter_ratio_feet'], '.2f')}, "
                  f"ASR {_fmt(s['asr'], '.3f')}", flush=True)
        data = data_label(ROOT / e.data_report)
        report = finite_or_none({"profile": cfg.profile_name, "data": data, "reference": ref, "rows": rows,
                                 "real_seeds": seeds, "real_seeds_note": seed_note, "skating": skating,
                                 "transitions_data": data_transitions, "still_seeds": still["summary"],
                                 "states": len(states), "num_frames": int(f.num_frames), "seed": int(e.seed)})
        tables = [study_table(rows, ref, cfg.profile_name, data, len(states), int(f.num_frames)),
                  seeds_table(seeds, seed_note, cfg.profile_name, f, training_max),
                  transitions_table(rows, data_transitions, still["summary"], cfg.profile_name, data)]
        if "model" in skating:
            tables.append(skating_table(skating, f.model, cfg.profile_name, data, len(states)))
        out_dir = ROOT / f.out_dir
        with atomic_path(out_dir) as tmp:
            tmp.mkdir()
            for t in tables:
                t.write(tmp)
            (tmp / "fidelity.json").write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
            plot_traces(curves, "speed", tmp / "speed.png", f"rollout fidelity ({cfg.profile_name} profile, {data})",
                        metric_cfg.fps, ylabel="pelvis horizontal speed (m/s)")
        for r in rows:
            if r.get("speed_ratio") is not None:
                name = re.sub(r"[^0-9A-Za-z_.:/ -]", "_", f"{r['group']}.{r['setting']}.speed_ratio")  # MLflow's charset
                run.log_metrics({name.replace(" ", "_")[:240]: r["speed_ratio"]})
        for name in ("fidelity.md", "fidelity.json", "real_seeds.md", "transitions.md", "speed.png"):
            run.log_artifact(out_dir / name, "studies/fidelity")
    print(f"wrote {out_dir}/fidelity.md")


def _public(spec: dict) -> dict:
    return {"group": spec["group"], "setting": spec["setting"], "checkpoint": _relative(spec["checkpoint"]),
            "num_steps": spec["num_steps"], "spacing": spec["spacing"], "ema": spec["ema"],
            "sampler": dict(spec["sampler"]), "overrides": dict(spec["overrides"]), "teacher_forcing": spec["teacher"]}


def study_table(rows: list[dict], ref: dict, profile: str, data: str, n: int, frames: int) -> Table:
    a, b = (window_key(w) for w in WINDOWS_S)
    cols = ["Cause", "Setting", "Speed 0-2 s (m/s)", "Speed 6-8 s (m/s)", "6-8 s / data", "Stopped",
            "Peak speed (m/s, worst sequence)",
            "Jitter pelvis / data", "Jitter feet / data", "Turn rate (deg/s)", "Turn bias (deg/s, + left)",
            "Spread (cm)", "ASR", "ANCR",
            "Targets (speed, jitter, ASR)"]
    fm = ["", "", ".2f", ".2f", ".2f", ".2f", ".1f", ".2f", ".2f", ".0f", "+.1f", ".1f", ".3f", ".3f", ""]
    mark = lambda ok: " ".join("✓" if ok[k] else "✗" for k in ("speed", "jitter", "asr"))  # noqa: E731
    body = [["data", "test chunks", ref[a], ref[b], 1.0, ref["stopped"], ref["peak_speed_max"], 1.0, 1.0,
             ref["turn_rate"], ref["turn_bias"], None, ref["asr"], ref["ancr"], ""]]
    for r in rows:
        if "missing" in r:
            body.append([r["group"], r["setting"], *[None] * 12, r["missing"]])
            continue
        bad = f" ({r['non_finite']} non-finite)" if r.get("non_finite") else ""
        body.append([r["group"], r["setting"], r[a], r[b], r["speed_ratio"], r["stopped"], r["peak_speed_max"],
                     r["jitter_ratio_pelvis"], r["jitter_ratio_feet"], r["turn_rate"], r["turn_bias"], 100 * r["spread_m"], r["asr"], r["ancr"],
                     mark(r["targets"]) + bad])
    caption = (f"Profile: {profile}; data: {data}; {n} initial states (first two frames of "
               f"non-overlapping test chunks, eval.fidelity.subsets, random betas N(0, I), seed 0), {frames} frames. Data jitter (mean |acceleration|): "
               f"pelvis {ref['jitter_pelvis']:.1f} m/s², feet {ref['jitter_feet']:.1f} m/s². 'Stopped': share of "
               f"sequences slower than 0.2 m/s over seconds 6-8. Peak speed: the fastest frame-to-frame pelvis speed of the worst sequence (a jump that the means hide). Spread: how far the pelvis at the end of the first segment varies over 8 noise draws from the same seed (std, mean over states; near 0: the model ignores its noise and returns one mean future, which slows down segment after segment). Turn bias: signed yaw rate (the data's own bias comes from its finite number of left and right turns). Targets: speed 6-8 s within 25 % of the data's, "
               f"jitter within 1.5x, ASR <= max(2x the data's, 0.05). Every row changes one thing against the first "
               f"model row; checkpoints as named in fidelity.json.")
    return Table("fidelity", "Rollout fidelity: speed, jitter and skating by cause", cols, body, fm, caption,
                 _not_paper(data))


def skating_table(skating: dict, model: str, profile: str, data: str, n: int) -> Table:
    """Where the pipeline model's skating frames are, against the data's (:func:`skating_breakdown`)."""
    cols = ["Where", "Frames (share)", "Skating rate", "Share of all skating frames", "Data: frames", "Data: skating rate"]
    ref = skating["data"]["speed"]
    band = lambda r: f"pelvis {r['low']:g}-{r['high']:g} m/s" if np.isfinite(r["high"]) else f"pelvis above {r['low']:g} m/s"  # noqa: E731
    body = [[band(r), r["frames"], r["rate"], r["share"], d["frames"], d["rate"]]
            for r, d in zip(skating["model"]["speed"], ref)]
    body += [[f"segment frame {r['position']}" + (" (the next seed)" if r["position"] == 0 else ""),
              r["frames"], r["rate"], r["share"], None, None] for r in skating["model"]["position"]]
    caption = (f"Profile: {profile}; data: {data}; {model} as evaluated, the study's {n} initial states. A frame "
               f"skates when both feet are below the contact height and both move faster than the skating speed "
               f"(ASR's definition). Segment frame k: the k-th frame of each segment, the step into it included "
               f"(frame 0 is the seed, the previous segment's last predicted state). The speed bands say in which "
               f"motion the skating happens, the positions whether it grows along the predicted horizon.")
    return Table("skating", f"Where {model} skates", cols, body, ["", ".3f", ".3f", ".2f", ".3f", ".3f"], caption, [])


def transitions_table(rows: list[dict], data_rates: dict, data_still: dict, profile: str, data: str) -> Table:
    """Standing and moving, window by window (:func:`segment_transitions`), and restarts from the
    data's still moments (:func:`_restarts`), for the data and every row of the study."""
    cols = ["Cause", "Setting", "Start rate (after a standing window)", "Stop rate (after a moving window)",
            "Long-run moving share",
            "Still seeds: start (model)", "Still seeds: start (data)", "Still seeds: median speed (model)",
            "Still seeds: median speed (data)", "Still seeds: 90th pct speed (model)", "Still seeds: 90th pct speed (data)"]
    fm = ["", "", ".3f", ".3f", ".2f", ".3f", ".3f", ".3f", ".3f", ".2f", ".2f"]
    d = data_still
    body = [["data", "test sequences", data_rates["start"], data_rates["stop"], data_rates["moving_share"],
             None, d["start"], None, d["median"], None, d["p90"]]]
    for r in rows:
        if "transitions" not in r:
            continue
        t, m = r["transitions"], r.get("restarts") or {}
        body.append([r["group"], r["setting"], t["start"], t["stop"], t["moving_share"], m.get("start"), d["start"] if m else None,
                     m.get("median"), d["median"] if m else None, m.get("p90"), d["p90"] if m else None])
    caption = (f"Profile: {profile}; data: {data}. Windows of 14 frames (one segment) stand when their mean pelvis "
               f"speed is below {MOVING_SPEED} m/s. Start rate, stop rate: how often the next window moves after a "
               f"standing one, P(start | standing), and stands after a moving one, P(stop | moving); the data's over all test sequences, each "
               f"row's over its rollouts of the study. Long-run moving share = start / (start + stop): where a process "
               f"with these rates ends, whatever it starts from; a model that (almost) never starts again from "
               f"standing ends standing, however well it walks. Still seeds: one segment (teacher forced) from each of "
               f"{d['seeds']} still moments of the test data (the 14 frames before slower than {MOVING_SPEED} m/s on average, "
               f"the seed slower than {STILL_SPEED} m/s; {d['found']} found, a seeded random pick), the sequence's own betas: the share "
               f"of segments that start moving and their mean speeds, model vs what the data did next at the same "
               f"moments. A model median above the data's with a far lower 90th percentile hedges: it drifts at the "
               f"mean of 'stay' and 'start' instead of choosing one (it ignores its noise there).")
    return Table("transitions", "Standing and moving: how often rollouts start and stop, against the data", cols,
                 body, fm, caption, _not_paper(data))


def _not_paper(data: str) -> list[str]:
    """The NOT-a-reproduction note of a table, unless its data are AMASS."""
    return [NOT_PAPER] if "amass" not in data.lower() or "not amass" in data.lower() else []


def seeds_table(rows: list[dict], note: str, profile: str, f: DictConfig, training_max_deg: np.ndarray) -> Table:
    a, b = (window_key(w) for w in WINDOWS_S)
    narrow = [f"{JOINT_NAMES[j + 1]} {m:.0f}°" for j, m in enumerate(training_max_deg) if m < 10]
    range_note = f" (the training data rotates these joints by at most: {', '.join(narrow)})" if narrow else ""
    cols = ["Clip", "Setting", "Clip speed (m/s)", "Speed 0-2 s", "Speed 6-8 s", "Jitter pelvis (m/s²)", "Jitter feet (m/s²)",
            "Turn rate (deg/s)", "ASR", "Keeps moving (6-8 s >= half the clip's)",
            "Seed frames swept", "Stopped", "At the clip's pace", "Runs away", "Joints beyond the training range"]
    fm = ["", "", ".2f", ".2f", ".2f", ".1f", ".1f", ".0f", ".3f", "", "", ".2f", ".2f", ".2f", ""]
    body = [[r["clip"], r["setting"], *[None] * 7, r["error"], None, None, None, None, None] if "error" in r else
            [r["clip"], r["setting"], r["clip_speed"], r[a], r[b], r["jitter_pelvis"], r["jitter_feet"], r["turn_rate"], r["asr"],
             "yes" if r["keeps_moving"] else "no", len(r["sweep_frames"]), r["sweep_stopped"], r["sweep_at_pace"],
             r["sweep_runs_away"], ", ".join(r["unseen_joints"]) or "none"] for r in rows]
    caption = (f"Profile: {profile}; K={f.num_steps}; real clips from {f.seed_dir} (never trained on), "
               f"seeded at their frame {f.seed_frame} (30 fps), the clip's own betas, {f.num_frames} frames. "
               f"Setting: {f.model} as evaluated, each training recipe (its own model) and {f.model} under each "
               f"temperature row of fidelity.md. "
               f"Sweep: the same from {f.seed_sweep} seed frames spread over each clip, the shares of continuations "
               f"that stopped (6-8 s below 0.2 m/s), kept the clip's pace (0.5x-1.5x its speed) or ran away "
               f"(above 2x). Why so many end standing: transitions.md (once it stands, the model hardly ever starts "
               f"again). Joints beyond the training range: those whose "
               f"local rotation exceeds the largest the training data has for that joint in over half the clip's "
               f"frames{range_note}. "
               + (note or "Clip speed: its mean pelvis speed over the whole clip."))
    return Table("real_seeds", "Continuations of real motion the model never saw", cols, body, fm, caption, [])


if __name__ == "__main__":
    main()
