"""Diagnostic ``fidelity`` (DVC stage): why rollouts lose speed or jitter, one measured cause per row.

    python pipelines/fidelity.py profile=cpu

From the realism protocol's initial states (or ``diagnostics.fidelity.subsets``; test split, random
betas, ``eval.seed``), InContext rolls out ``diagnostics.fidelity.num_frames`` frames under one
change per row, grouped by cause (:func:`primal.diagnostics.rows.settings`):

- training recipe (``compare_models``): the same network trained on raw states, as released, vs
  the profile's recipe (``train.normalize``: standardised states; docs/state.md);
- training budget: the checkpoints saved during the model's own pretraining (``steps/``, from
  ``train.keep_steps``), EMA vs raw weights;
- sampler: K and the timestep spacing;
- temperature (``temperatures``: x the noise of the early steps, where a segment's branch is chosen,
  against the pipeline row's, ``sampler``: the motor model's, conf/sampler/free_motion.yaml);
- post-processing: reprojection, snapping, inertialization (and its velocity term) switched off;
- seed velocity: the next seed's velocity from the predicted channel vs from FK differences;
- exposure: every segment seeded from the real data (teacher forcing) instead of from the model.

Each row gives the pelvis speed over seconds 0-2 and 6-8 against the test chunks', the jitter of
pelvis and feet against the data's, ASR, ANCR and whether the targets hold
(:func:`primal.diagnostics.measures.meets_targets`) and that pace by where the rollouts start
(:func:`~primal.diagnostics.measures.pace_by_seed`); the pipeline, recipe and temperature rows also
restart from still moments of the data (:mod:`primal.diagnostics.restarts`) and continue its steady walks
(:mod:`primal.diagnostics.paces`). Continuations of real
clips are a separate diagnostic (:mod:`primal.diagnostics.real_seeds`). Writes
``reports/diagnostics/fidelity/{fidelity,skating,transitions,seed_paces,paces}.{md,csv,tex}``, ``fidelity.json``,
``speed.png`` and ``seed_paces.png`` at once; logs to MLflow. Rollouts run on ``eval.device``.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from primal.diagnostics.context import make_context
from primal.diagnostics.fidelity_tables import (SEED_PARTS, fidelity_table, pace_table, seed_pace_table,
                                                skating_table, transitions_table)
from primal.diagnostics.measures import (WINDOWS_S, fidelity_stats, meets_targets, pace_by_seed, seed_parts,
                                         segment_transitions, skating_breakdown, summarize_fidelity, window_key)
from primal.diagnostics.outputs import write_outputs
from primal.diagnostics.paces import keeps_pace, steady_moments
from primal.diagnostics.restarts import restarts, still_seeds
from primal.diagnostics.rollouts import rollout
from primal.diagnostics.rows import generator, public, seeds_real, settings
from primal.eval.protocols import finite_or_none, traces
from primal.report.figures import plot_traces
from primal.report.tables import fmt
from primal.stages.common import tracked


SEED_PARTS_SHOWN = {k: f"from {v}" for k, v in SEED_PARTS.items() if k != "all"}   # seed_paces.png's panels


def plot_figures(out: Path, curves: dict, title: str, fps: float) -> None:
    """``speed.png`` (every row's mean pelvis speed over time) and ``seed_paces.png`` (the same per part of
    :func:`~primal.diagnostics.measures.seed_parts`)."""
    ylabel = "pelvis horizontal speed (m/s)"
    plot_traces(curves, "speed", out / "speed.png", title, fps, ylabel=ylabel)
    plot_traces(curves, "speed", out / "seed_paces.png", title, fps, ylabel=ylabel, panels=SEED_PARTS_SHOWN)


def run(cfg: DictConfig, root: Path) -> None:
    """Stage ``fidelity``: every row of :func:`settings` -> ``diagnostics.fidelity.out_dir``."""
    e, f = cfg.eval, cfg.diagnostics.fidelity
    frames = int(f.num_frames)
    subsets = OmegaConf.to_container(f.subsets if f.subsets is not None else e.realism.subsets)
    ctx = make_context(cfg, root, subsets, frames, num_betas=int(f.num_betas))
    states, metric_cfg, test, seed = ctx.states, ctx.metric_cfg, ctx.store("test"), ctx.seed
    betas = ctx.betas.to(ctx.device)
    ref = summarize_fidelity(fidelity_stats(states.joints[:, :frames], metric_cfg))
    data_joints = torch.from_numpy(states.joints[:, :frames]).double()
    openings = np.asarray(states.starts) == 0   # the chunks that start at a sequence's first frame
    parts = seed_parts(data_joints, openings, metric_cfg)

    def speed_traces(joints: torch.Tensor) -> dict:  # mean speed over time, of all and of each part with seeds
        return {"speed": traces(joints, metric_cfg)["speed"],
                **{f"speed@{k}": traces(joints[m], metric_cfg)["speed"] for k, m in parts.items() if k != "all" and m.any()}}
    rows, curves = [], {"ground_truth": speed_traces(data_joints)}
    skating = {"data": skating_breakdown(data_joints, metric_cfg)}
    test_joints = [test.joints[o:o + n] for o, n in zip(test.offsets, test.lengths)]
    data_transitions = segment_transitions(test_joints, metric_cfg)
    still = still_seeds(test, test_joints, metric_cfg, int(f.still_seeds), seed)
    steady = steady_moments(test, test_joints, metric_cfg, int(f.steady_walks), seed)
    with tracked(cfg, Path(f.out_dir).name) as run_:  # its DVC stage: fidelity, fidelity_causes, fidelity_recipes
        for spec in settings(f, ctx.root / e.model_dir):
            if not Path(spec["checkpoint"]).is_file():
                rows.append({**public(spec, ctx.root), "missing": f"{ctx.relative(spec['checkpoint'])} not found"})
                print(f"{spec['setting']}: {rows[-1]['missing']}", flush=True)
                continue
            gen = generator(spec, ctx.device, ctx.runtime)
            joints, breaks, spread, per = rollout(gen, spec, states, betas, frames, seed, int(e.batch_size), ctx.device)
            s = {**summarize_fidelity(fidelity_stats(joints, metric_cfg, breaks=breaks), ref), "spread_m": spread}
            ok = meets_targets(s, ref)
            rows.append({**public(spec, ctx.root), **s, "targets": ok,
                         "transitions": segment_transitions(joints, metric_cfg, per),
                         "seed_paces": pace_by_seed(joints, data_joints, parts, metric_cfg)})
            if seeds_real(spec):  # + restarts from the data's still moments, continuations of its steady walks
                rows[-1]["restarts"] = restarts(gen, test, still, int(f.num_betas), metric_cfg, seed, ctx.device)
                rows[-1]["paces"] = keeps_pace(gen, test, steady, int(f.num_betas), metric_cfg, seed, frames, ctx.device)
                curves[spec["setting"]] = speed_traces(joints)
            if spec["group"] == "pipeline":
                skating["model"] = skating_breakdown(joints, metric_cfg, per)
            print(f"{spec['group']:22s} {spec['setting']:48s} speed 6-8 s {fmt(s[window_key(WINDOWS_S[-1])], '.2f')} "
                  f"(x{fmt(s['speed_ratio'], '.2f')}), jitter feet x{fmt(s['jitter_ratio_feet'], '.2f')}, "
                  f"ASR {fmt(s['asr'], '.3f')}", flush=True)
        data = ctx.data
        report = finite_or_none({"profile": ctx.profile, "runtime": ctx.runtime, "data": data, "reference": ref, "rows": rows,
                                 "skating": skating, "transitions_data": data_transitions,
                                 "still_seeds": still["summary"], "steady_walks": steady["summary"], "states": len(states), "num_frames": frames,
                                 "seed": seed})
        tables = [fidelity_table(rows, ref, ctx.setting, data, len(states), frames, seed),
                  transitions_table(rows, data_transitions, still["summary"], ctx.setting, data),
                  seed_pace_table(rows, ctx.setting, data, len(states)),
                  pace_table(rows, steady["summary"], ctx.setting, data, frames)]
        if "model" in skating:
            tables.append(skating_table(skating, f.model, ctx.setting, data, len(states)))
        out_dir = ctx.root / f.out_dir
        write_outputs(out_dir, run_, "diagnostics/fidelity", tables=tables, documents={"fidelity.json": report},
                      extra=lambda tmp: plot_figures(tmp, curves, f"rollout fidelity ({ctx.profile} profile, {data})",
                                                     metric_cfg.fps),
                      log=["fidelity.md", "fidelity.json", "transitions.md", "seed_paces.md", "paces.md", "speed.png",
                           "seed_paces.png"])
        for r in rows:
            if r.get("speed_ratio") is not None:
                name = re.sub(r"[^0-9A-Za-z_.:/ -]", "_", f"{r['group']}.{r['setting']}.speed_ratio")  # MLflow's charset
                run_.log_metrics({name.replace(" ", "_")[:240]: r["speed_ratio"]})
    print(f"wrote {out_dir}/fidelity.md")
