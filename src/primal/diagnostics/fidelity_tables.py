"""The fidelity diagnostic's tables: ``fidelity`` (one row per cause), ``skating`` (where the
pipeline's model skates), ``transitions`` (how often rollouts start and stop), ``seed_paces`` (the pace
by where the rollouts start) and ``paces`` (whether they keep the pace of the data's steady walks). Every threshold a
caption states is formatted from the constant that defines it (:mod:`primal.diagnostics.measures`).
"""
from __future__ import annotations

import numpy as np

from primal.data.pace_changes import band_label
from primal.diagnostics.context import not_paper
from primal.diagnostics.measures import (ASR_FACTOR, ASR_FLOOR, BRISK_SPEED, JITTER_FACTOR, KEEPS_MOVING, MOVING_SPEED, RUNAWAY,
                                         SEGMENT_FRAMES, SPEED_TOLERANCE, STEADY_S, STEADY_TOLERANCE, STILL_SPEED,
                                         STOPPED_SPEED, WALKING_SPEED, WINDOWS_S, window_key)
from primal.diagnostics.paces import PACE_BINS
from primal.diagnostics.rollouts import SPREAD_DRAWS
from primal.report.tables import Table


def span(window: tuple[float, float]) -> str:
    """A window of seconds as the captions write it: ``6-8``."""
    a, b = window
    return f"{a:g}-{b:g}"


def fidelity_table(rows: list[dict], ref: dict, profile: str, data: str, n: int, frames: int, seed: int) -> Table:
    """One row per cause (:func:`primal.diagnostics.rows.settings`) against the data's own row ``ref``."""
    a, b = (window_key(w) for w in WINDOWS_S)
    first, last = (span(w) for w in WINDOWS_S)
    cols = ["Cause", "Setting", f"Speed {first} s (m/s)", f"Speed {last} s (m/s)", f"{last} s / data", "Stopped",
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
               f"non-overlapping test chunks, diagnostics.fidelity.subsets, random betas N(0, I), seed {seed}), {frames} frames. Data jitter (mean |acceleration|): "
               f"pelvis {ref['jitter_pelvis']:.1f} m/s², feet {ref['jitter_feet']:.1f} m/s². 'Stopped': share of "
               f"sequences slower than {STOPPED_SPEED:g} m/s over seconds {last}. Peak speed: the fastest frame-to-frame pelvis speed of the worst sequence (a jump that the means hide). "
               f"Spread: how far the pelvis at the end of the first segment varies over {SPREAD_DRAWS} noise draws from the same seed (std, mean over states; near 0: the model ignores its noise and returns one mean future, which slows down segment after segment). Turn bias: signed yaw rate (the data's own bias comes from its finite number of left and right turns). "
               f"Targets: speed {last} s within {SPEED_TOLERANCE * 100:g} % of the data's, "
               f"jitter within {JITTER_FACTOR:g}x, ASR <= max({ASR_FACTOR:g}x the data's, {ASR_FLOOR:g}). Every row changes one thing against the first "
               f"model row (the training-budget rows: checkpoints of the model they name, trained with its own recipe); "
               f"checkpoints as named in fidelity.json.")
    return Table("fidelity", "Rollout fidelity: speed, jitter and skating by cause", cols, body, fm, caption,
                 not_paper(data))


def skating_table(skating: dict, model: str, profile: str, data: str, n: int) -> Table:
    """Where the pipeline model's skating frames are, against the data's (:func:`skating_breakdown`)."""
    cols = ["Where", "Frames (share)", "Skating rate", "Share of all skating frames", "Data: frames", "Data: skating rate"]
    ref = skating["data"]["speed"]
    band = lambda r: f"pelvis {r['low']:g}-{r['high']:g} m/s" if np.isfinite(r["high"]) else f"pelvis above {r['low']:g} m/s"  # noqa: E731
    body = [[band(r), r["frames"], r["rate"], r["share"], d["frames"], d["rate"]]
            for r, d in zip(skating["model"]["speed"], ref)]
    body += [[f"segment frame {r['position']}" + (" (the next seed)" if r["position"] == 0 else ""),
              r["frames"], r["rate"], r["share"], None, None] for r in skating["model"]["position"]]
    caption = (f"Profile: {profile}; data: {data}; {model} as in the pipeline row, the study's {n} initial states. A frame "
               f"skates when both feet are below the contact height and both move faster than the skating speed "
               f"(ASR's definition). Segment frame k: the k-th frame of each segment, the step into it included "
               f"(frame 0 is the seed, the previous segment's last predicted state). The speed bands say in which "
               f"motion the skating happens, the positions whether it grows along the predicted horizon.")
    return Table("skating", f"Where {model} skates", cols, body, ["", ".3f", ".3f", ".2f", ".3f", ".3f"], caption, [])


def transitions_table(rows: list[dict], data_rates: dict, data_still: dict, profile: str, data: str) -> Table:
    """Standing and moving, window by window (:func:`segment_transitions`), and restarts from the
    data's still moments (:func:`primal.diagnostics.restarts.restarts`), for the data and every row."""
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
    caption = (f"Profile: {profile}; data: {data}. Windows of {SEGMENT_FRAMES} frames (one segment) stand when their mean pelvis "
               f"speed is below {MOVING_SPEED} m/s. Start rate, stop rate: how often the next window moves after a "
               f"standing one, P(start | standing), and stands after a moving one, P(stop | moving); the data's over all test sequences, each "
               f"row's over its rollouts of the study. Long-run moving share = start / (start + stop): where a process "
               f"with these rates ends, whatever it starts from; a model that (almost) never starts again from "
               f"standing ends standing, however well it walks. Still seeds: one segment (teacher forced) from each of "
               f"{d['seeds']} still moments of the test data (the {SEGMENT_FRAMES} frames before slower than {MOVING_SPEED} m/s on average, "
               f"the seed slower than {STILL_SPEED} m/s; {d['found']} found, a seeded random pick), the sequence's own betas: the share "
               f"of segments that start moving and their mean speeds, model vs what the data did next at the same "
               f"moments. A model median above the data's with a far lower 90th percentile hedges: it drifts at the "
               f"mean of 'stay' and 'start' instead of choosing one (it ignores its noise there).")
    return Table("transitions", "Standing and moving: how often rollouts start and stop, against the data", cols,
                 body, fm, caption, not_paper(data))


SEED_PARTS = {"all": "all", "opening": "standing, a sequence's opening", "standing": "standing, elsewhere",
              "moving": "moving"}   # pace_by_seed's parts, as the table names them


def seed_pace_table(rows: list[dict], profile: str, data: str, n: int) -> Table:
    """The last window's pace of every row by where its rollouts start
    (:func:`primal.diagnostics.measures.pace_by_seed`), model vs data."""
    last = span(WINDOWS_S[-1])
    cols = ["Cause", "Setting", "Initial states", "Seeds", f"{last} s (model, m/s)", f"{last} s (data, m/s)",
            f"{last} s / data", f">= {BRISK_SPEED:g} m/s (model)", f">= {BRISK_SPEED:g} m/s (data)"]
    fm = ["", "", "", "", ".2f", ".2f", ".2f", ".0%", ".0%"]
    body = [[r["group"], r["setting"], label] + [p[part][k] for k in ("seeds", "model", "data", "ratio", "model_brisk",
                                                                        "data_brisk")]
            for r in rows for p in [r.get("seed_paces")] if p for part, label in SEED_PARTS.items()]
    caption = (f"Profile: {profile}; data: {data}. The study's {n} initial states by what the data does first: "
               f"standing where its first {SEGMENT_FRAMES} frames average below {MOVING_SPEED} m/s, at a sequence's "
               f"first frame (its opening) or elsewhere, and moving. Per part, the mean pelvis speed over {last} s of "
               f"each row's rollouts and of the data from the same states, and the shares at least {BRISK_SPEED:g} m/s "
               f"fast. The pooled '{last} s / data' of fidelity.md is the first line of each row. A sequence of the "
               "embedded corpus opens with a short stand before its first action, so the data sets off from its "
               "openings within seconds and speeds up to that action's pace; a model that sets off there but "
               "stays slow loses its pooled pace in that part (seed_paces.png: the mean speeds over time).")
    return Table("seed_paces", f"Where the {last} s pace goes: rollouts by where they start", cols, body, fm,
                 caption, not_paper(data))


def pace_table(rows: list[dict], data_paces: dict, profile: str, data: str, frames: int) -> Table:
    """Continuations of the data's steady walks (:func:`primal.diagnostics.paces.keeps_pace`), model vs data:
    all of them, then per walker's pace (``PACE_BINS``)."""
    last = span(WINDOWS_S[-1])
    cols = ["Cause", "Setting", "Walker's pace (m/s)", "Moments", "First segment / pace (median)",
            f"{last} s / pace (median)", f"Keep moving ({last} s >= {KEEPS_MOVING:g}x the pace)",
            f"Run away ({last} s > {RUNAWAY:g}x)"]
    fm = ["", "", "", "", ".2f", ".2f", ".0%", ".0%"]
    line = lambda cause, setting, paces, p: [cause, setting, paces, p["moments"], p["first_segment"],  # noqa: E731
                                             p["last_window"], p["keeps_moving"], p["runs_away"]]
    d = data_paces
    body = []
    for cause, setting, p in [("data", "test sequences", d)] + [(r["group"], r["setting"], r["paces"]) for r in rows
                                                                 if r.get("paces")]:
        body += [line(cause, setting, "all", p)] + [line(cause, setting, band_label(*b["paces"]), b) for b in p.get("by_pace", [])]
    bins = ", ".join(band_label(lo, hi) for lo, hi in PACE_BINS)
    caption = (f"Profile: {profile}; data: {data}. {d['moments']} moments of the test data after {STEADY_S:g} s of steady "
               f"walking (a mean pelvis speed, the pace, of at least {WALKING_SPEED:g} m/s, every third of a second "
               f"within {STEADY_TOLERANCE:.0%} of it; {d['found']} found, a seeded random pick taken in turn from each "
               f"pace: {bins} m/s), each continued for "
               f"{frames} frames from its own state and betas: the mean pelvis speed over the first segment "
               f"({SEGMENT_FRAMES} frames) and over {last} s as shares of the pace, model vs what the data did next at "
               "the same moments. A first segment faster than the data's, compounded segment after segment, is a model "
               "that speeds up every walk it continues (real_seed_targets.md: the same on real clips).")
    return Table("paces", "Steady walks continued: does the model keep the walker's pace?", cols, body, fm, caption,
                 not_paper(data))
