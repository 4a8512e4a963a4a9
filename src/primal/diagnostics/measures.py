"""Rollout fidelity measures: does generated motion keep moving like its data? (speed loss and jitter)

Per sequence of world joints (B, T, 22, 3), Y-up, 30 fps:

- ``speed_<a>_<b>s``: mean horizontal pelvis speed (m/s) over seconds [a, b) (frame differences);
- ``jitter_pelvis`` / ``jitter_feet``: mean |second difference| x fps^2 (m/s^2) of the pelvis and of
  the two foot joints (mean of both): the frame-to-frame acceleration the motion carries;
- ``turn_rate``: mean |change of the facing yaw| (deg/s, facing from the hips): a body that spins
  in place scores high where its pelvis speed looks fine;
- ``turn_bias``: the same change of yaw with its sign (deg/s; + = turning left, about +y): a
  model that drifts to one side unguided shows it here, the data's own bias beside it;
- ``stopped``: 1 when the pelvis moves slower than ``STOPPED_SPEED`` over the last window;
- ``peak_speed``: the fastest frame-to-frame pelvis speed (m/s): a jump that a mean hides
  (the summary adds ``peak_speed_max``, the worst sequence's);
- ASR and ANCR of :mod:`primal.eval.metrics`.

:func:`fidelity_stats` computes them; :func:`summarize_fidelity` gives their means and, against a
reference (the data's own rows), the ratios the fidelity diagnostic's targets are stated in
(:func:`meets_targets`; the thresholds are the constants below, which the captions quote).

:func:`segment_transitions` says how often a motion starts moving again from standing and stops
from moving, window by window (a rollout that never restarts ends standing, however well it walks);
:func:`pace_by_seed` splits the last window's pace by where the rollouts start: a sequence's standing opening,
other standing, moving.
:func:`steady_walks` finds the moments where a motion has walked steadily for a while, and what it
did next: where a continuation shows whether a model keeps a walker's pace.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import torch

from primal.body.skeleton import JOINT_NAMES
from primal.eval.metrics import MetricConfig, ancr, asr, facing_directions

WINDOWS_S: tuple[tuple[float, float], ...] = ((0.0, 2.0), (6.0, 8.0))
STOPPED_SPEED = 0.2  # m/s
SEGMENT_FRAMES = 14  # frames of one segment: the windows of :func:`segment_transitions` and :func:`still_seed_frames`
# the targets (:func:`meets_targets`): speed over the last window within SPEED_TOLERANCE of the data's,
# jitter within JITTER_FACTOR x the data's, ASR <= max(ASR_FACTOR x the data's, ASR_FLOOR)
SPEED_TOLERANCE = 0.25
JITTER_FACTOR = 1.5
ASR_FACTOR = 2
ASR_FLOOR = 0.05
# continuations of real clips (:func:`pace_outcomes`): at the clip's pace within PACE x its speed,
# running away above RUNAWAY x; :func:`unseen_joints`: beyond the training range in over UNSEEN_SHARE of the frames
PACE = (0.5, 1.5)
RUNAWAY = 2.0
KEEPS_MOVING = 0.5   # a continuation keeps moving when its last window is at least this x the pace it continues
UNSEEN_SHARE = 0.5


def window_key(window: tuple[float, float]) -> str:
    a, b = window
    return f"speed_{a:g}_{b:g}s"


def _accel(p: torch.Tensor, fps: float, keep: torch.Tensor) -> torch.Tensor:
    """(B, T, 3) -> (B,) mean |p[t+1] - 2 p[t] + p[t-1]| fps^2 over the frames t where ``keep`` (T-2,)."""
    return (p[:, 2:] - 2 * p[:, 1:-1] + p[:, :-2]).norm(dim=-1)[:, keep].mean(1) * fps ** 2


def pelvis_speed(j: torch.Tensor, cfg: MetricConfig) -> torch.Tensor:
    """(B, T, J, 3) -> (B, T-1) horizontal pelvis speed (m/s) from each frame to the next."""
    hor = list(cfg.horizontal_axes)
    pel = j[:, :, cfg.pelvis_joint]
    return (pel[:, 1:, hor] - pel[:, :-1, hor]).norm(dim=-1) * cfg.fps


def sequence_speeds(joints: Sequence, cfg: MetricConfig) -> list[np.ndarray]:
    """Sequences of joints (each (T_i, J, 3)) -> their (T_i - 1,) horizontal pelvis speeds (m/s)."""
    return [pelvis_speed(torch.from_numpy(np.asarray(j, np.float64))[None], cfg)[0].numpy() for j in joints]


def fidelity_stats(joints, cfg: MetricConfig | None = None,
                   windows: Sequence[tuple[float, float]] = WINDOWS_S,
                   breaks: Sequence[int] = ()) -> dict[str, np.ndarray]:
    """Per-sequence fidelity figures (module docstring) of joints (B, T, 22, 3) -> {name: (B,)}.

    ``breaks``: frames where the motion restarts (e.g. every segment of a teacher-forced rollout):
    differences across a break are left out of the speeds and the jitter."""
    cfg = cfg or MetricConfig()
    j = torch.as_tensor(np.asarray(joints), dtype=torch.float64)
    if j.dim() != 4 or j.shape[1] < 3:
        raise ValueError(f"expected joints (B, T >= 3, J, 3), got {tuple(j.shape)}")
    t = j.shape[1]
    step_ok = torch.ones(t - 1, dtype=torch.bool)  # difference t -> t+1
    for k in breaks:
        if 0 < k < t:
            step_ok[k - 1] = False
    acc_ok = step_ok[1:] & step_ok[:-1]
    pel = j[:, :, cfg.pelvis_joint]
    speed = pelvis_speed(j, cfg)  # (B, T-1)
    out: dict[str, np.ndarray] = {}
    for w in windows:
        a, b = (int(round(s * cfg.fps)) for s in w)
        b = min(b, speed.shape[1])
        if a >= b or not step_ok[a:b].any():
            out[window_key(w)] = np.full(j.shape[0], np.nan)
            continue
        out[window_key(w)] = speed[:, a:b][:, step_ok[a:b]].mean(1).numpy()
    feet = list(cfg.foot_joints)
    out["jitter_pelvis"] = _accel(pel, cfg.fps, acc_ok).numpy()
    out["jitter_feet"] = torch.stack([_accel(j[:, :, f], cfg.fps, acc_ok) for f in feet]).mean(0).numpy()
    face = facing_directions(j, cfg)  # (B, T, 2) ground facing (x, z)
    yaw = torch.atan2(face[..., 0], face[..., 1])
    dyaw = torch.remainder(yaw[:, 1:] - yaw[:, :-1] + math.pi, 2 * math.pi) - math.pi
    out["turn_rate"] = (dyaw.abs()[:, step_ok].mean(1) * cfg.fps * 180 / math.pi).numpy()
    out["turn_bias"] = (dyaw[:, step_ok].mean(1) * cfg.fps * 180 / math.pi).numpy()
    out["stopped"] = (out[window_key(windows[-1])] < STOPPED_SPEED).astype(np.float64)
    out["peak_speed"] = speed[:, step_ok].max(1).values.numpy()
    out["asr"] = asr(j, cfg).values.numpy()
    out["ancr"] = ancr(j, cfg).values.numpy()
    return out


SPEED_BANDS = (0.0, 0.1, 0.3, 0.6, 1.0, 1.5, 2.0, 3.0, math.inf)  # m/s, pelvis (for :func:`skating_breakdown`)


def _rates(skate: np.ndarray, where: np.ndarray) -> dict[str, float | None]:
    n = int(where.sum())
    return {"frames": n / where.size, "rate": float(skate[where].mean()) if n else None,
            "share": float(skate[where].sum() / max(skate.sum(), 1))}


def skating_breakdown(joints, cfg: MetricConfig | None = None, frames_per_segment: int | None = None,
                      bands: Sequence[float] = SPEED_BANDS) -> dict[str, list[dict]]:
    """Where ASR's skating frames are. ``speed``: per pelvis-speed band, the share of frames in it,
    their skating rate and their share of all skating frames; ``position`` (with
    ``frames_per_segment``): the same per frame position within a segment (0: the seed, whose
    step in is the previous segment's last predicted one)."""
    cfg = cfg or MetricConfig()
    j = torch.as_tensor(np.asarray(joints), dtype=torch.float64)
    skate = asr(j, cfg).frames.numpy()  # (B, T-1): frame t + 1 skates
    speed = pelvis_speed(j, cfg).numpy()
    out = {"speed": [{"low": lo, "high": hi, **_rates(skate, (speed >= lo) & (speed < hi))}
                     for lo, hi in zip(bands[:-1], bands[1:])]}
    if frames_per_segment:
        pos = np.broadcast_to(np.arange(1, skate.shape[1] + 1) % frames_per_segment, skate.shape)
        out["position"] = [{"position": p, **_rates(skate, pos == p)} for p in range(frames_per_segment)]
    return out


MOVING_SPEED = 0.15  # m/s: a window whose mean pelvis speed is below this stands (:func:`segment_transitions`)
STILL_SPEED = 0.05   # m/s: a seed this slow at its own frame is still (:func:`still_seed_frames`)


def _window_speeds(speed: np.ndarray, frames: int) -> np.ndarray:
    """(..., T) frame speeds -> (..., T // frames) mean speed of each consecutive window."""
    k = speed.shape[-1] // frames
    return speed[..., : k * frames].reshape(*speed.shape[:-1], k, frames).mean(-1)


def segment_transitions(joints, cfg: MetricConfig | None = None, frames_per_segment: int = SEGMENT_FRAMES,
                        threshold: float = MOVING_SPEED) -> dict[str, float | int | None]:
    """How a motion switches between standing and moving, window by window (consecutive windows of
    ``frames_per_segment`` frames, standing when their mean pelvis speed is below ``threshold``).

    ``joints``: (B, T, J, 3) or a list of (T_i, J, 3). Returns ``start`` = P(the next window moves |
    this one stands), ``stop`` = P(the next stands | this one moves), the counts ``standing`` and
    ``moving`` they are estimated from, and ``moving_share`` = start / (start + stop): the share of
    time spent moving in the long run by a process that switches at these rates. A model that
    (almost) never starts from standing ends standing, however well it walks."""
    cfg = cfg or MetricConfig()
    seqs = joints if isinstance(joints, (list, tuple)) else np.asarray(joints)
    still, starts, moving, stops = 0, 0, 0, 0
    for j in seqs:
        j = torch.from_numpy(np.asarray(j, np.float64).copy())[None]
        w = _window_speeds(pelvis_speed(j, cfg)[0].numpy(), frames_per_segment) < threshold
        a, b = w[:-1], w[1:]
        still, starts = still + int(a.sum()), starts + int((a & ~b).sum())
        moving, stops = moving + int((~a).sum()), stops + int((~a & b).sum())
    start = starts / still if still else None
    stop = stops / moving if moving else None
    share = start / (start + stop) if start is not None and stop is not None and start + stop > 0 else None
    return {"start": start, "stop": stop, "standing": still, "moving": moving, "moving_share": share}


BRISK_SPEED = 1.0    # m/s: a rollout from standing "gets going" when its last window is at least this fast


def seed_parts(reference, openings=None, cfg: MetricConfig | None = None,
               frames: int = SEGMENT_FRAMES) -> dict[str, np.ndarray]:
    """Initial states by what the data ``reference`` ((B, T, J, 3)) does first, as (B,) masks: ``all``, then
    ``opening`` where it stands (its first ``frames`` frames slower than ``MOVING_SPEED``) at a sequence's
    first frame (``openings``, (B,) bool; none when not given), ``standing`` where it stands elsewhere and
    ``moving`` the rest."""
    d = pelvis_speed(torch.as_tensor(np.asarray(reference, np.float64)), cfg or MetricConfig()).numpy()
    standing = d[:, :frames].mean(1) < MOVING_SPEED
    opening = standing & (np.zeros(len(d), bool) if openings is None else np.asarray(openings, bool))
    return {"all": np.ones(len(d), bool), "opening": opening, "standing": standing & ~opening, "moving": ~standing}


def pace_by_seed(joints, reference, parts: dict[str, np.ndarray], cfg: MetricConfig | None = None,
                 window: tuple[float, float] = WINDOWS_S[-1]) -> dict[str, dict]:
    """The last window's mean pelvis speed of rollouts ``joints`` and of the data ``reference`` (both (B, T, J, 3),
    the same initial states) per part of ``parts`` (:func:`seed_parts`): the seeds, both speeds, their ratio and the shares
    at least ``BRISK_SPEED`` fast: a model whose starts never get going loses its pace from the openings, where
    the data sets off to its first action (docs/diffusion.md#starts-that-never-get-going)."""
    cfg = cfg or MetricConfig()
    v, d = (pelvis_speed(torch.as_tensor(np.asarray(j, np.float64)), cfg).numpy() for j in (joints, reference))
    a, b = (int(round(t * cfg.fps)) for t in window)
    b = min(b, v.shape[1], d.shape[1])   # as fidelity_stats: the window's frame steps that the motions have
    out = {}
    for name, m in parts.items():
        out[name] = {"seeds": int(m.sum()), "model": None, "data": None, "ratio": None, "model_brisk": None,
                     "data_brisk": None}
        if m.any() and a < b:  # rollouts that end before the window have no pace there
            mv, dv = v[m, a:b].mean(1), d[m, a:b].mean(1)
            out[name].update(model=float(mv.mean()), data=float(dv.mean()),
                             ratio=float(mv.mean() / dv.mean()) if dv.mean() > 0 else None,
                             model_brisk=float((mv >= BRISK_SPEED).mean()), data_brisk=float((dv >= BRISK_SPEED).mean()))
    return out


def still_seed_frames(speeds: Sequence[np.ndarray], frames: int = SEGMENT_FRAMES, threshold: float = MOVING_SPEED,
                      still: float = STILL_SPEED, stride: int = 5) -> list[tuple[int, int, float]]:
    """Moments where the data stands still: (sequence, frame f, the data's mean speed over the
    segment of ``frames`` frames that f starts, f .. f + frames - 1) for every ``stride``-th frame f
    whose ``frames`` preceding frame steps average below ``threshold`` and whose step into it is
    slower than ``still``. ``speeds``: per sequence (T_i - 1,) pelvis speeds, speed[t] from frame t
    to t + 1."""
    out = []
    for i, v in enumerate(speeds):
        for f in range(frames + 1, len(v) - frames, stride):
            if v[f - frames:f].mean() < threshold and v[f - 1] < still:
                out.append((i, f, float(v[f:f + frames - 1].mean())))
    return out


def _finite_mean(x: np.ndarray) -> float | None:
    x = np.asarray(x, np.float64)
    ok = np.isfinite(x)
    return float(x[ok].mean()) if ok.any() else None


def summarize_fidelity(stats: Mapping[str, np.ndarray], reference: Mapping[str, float] | None = None,
                       windows: Sequence[tuple[float, float]] = WINDOWS_S) -> dict[str, float | int | None]:
    """Means of :func:`fidelity_stats` (plus ``non_finite``: sequences with a NaN/inf figure) and,
    given the reference means, ``speed_ratio`` (last window), ``jitter_ratio_pelvis`` /
    ``jitter_ratio_feet`` (generated / reference)."""
    arr = {k: np.asarray(v, np.float64) for k, v in stats.items()}
    n = len(next(iter(arr.values())))
    bad = np.zeros(n, bool)
    for v in arr.values():
        bad |= ~np.isfinite(v)
    out: dict[str, float | int | None] = {k: _finite_mean(v) for k, v in arr.items()}
    out.update(num_sequences=int(n), non_finite=int(bad.sum()))
    if "peak_speed" in arr:
        peak = arr["peak_speed"][np.isfinite(arr["peak_speed"])]
        out["peak_speed_max"] = float(peak.max()) if peak.size else None
    if reference:
        last = window_key(windows[-1])

        def ratio(a, b):
            return None if out.get(a) is None or not reference.get(b) else out[a] / reference[b]
        out["speed_ratio"] = ratio(last, last)
        out["jitter_ratio_pelvis"] = ratio("jitter_pelvis", "jitter_pelvis")
        out["jitter_ratio_feet"] = ratio("jitter_feet", "jitter_feet")
        out["turn_ratio"] = ratio("turn_rate", "turn_rate")
    return out


WALKING_SPEED = 0.3   # m/s: a clip, or a steady stretch of the data, at least this fast on average walks
STEADY_S, STEADY_TOLERANCE = 2.0, 0.3   # a steady walk: STEADY_S s whose every third of a second is within
                                        # STEADY_TOLERANCE of their mean speed (:func:`steady_walks`)


def steady_walks(speeds: np.ndarray, fps: float, after: float = WINDOWS_S[-1][1], stride: int = 15,
                 frames: int = SEGMENT_FRAMES) -> list[tuple[int, float, float, float]]:
    """Moments after a steady walk in one sequence (``speeds``: (T - 1,) pelvis speeds, speed[t] from frame t
    to t + 1): every ``stride``-th frame f whose ``STEADY_S`` seconds before walk steadily, with ``after``
    seconds of the sequence left. Per moment: (f, the walk's mean speed before f (its pace), the speed over
    the last window ``WINDOWS_S[-1]`` after f and over the next ``frames`` steps, both as shares of that pace)."""
    n, third = int(round(STEADY_S * fps)), int(round(fps / 3))
    a, b = (int(round(t * fps)) for t in WINDOWS_S[-1])
    out = []
    for f in range(n, len(speeds) - int(round(after * fps)) + 1, stride):
        before = speeds[f - n:f]
        pace = float(before.mean())
        parts = before[: n // third * third].reshape(-1, third).mean(1)
        if pace >= WALKING_SPEED and (np.abs(parts / pace - 1) <= STEADY_TOLERANCE).all():
            out.append((f, pace, float(speeds[f + a:f + b].mean() / pace), float(speeds[f:f + frames].mean() / pace)))
    return out


def pace_outcomes(speeds, clip_speed: float, pace: tuple[float, float] = PACE,
                  runaway: float = RUNAWAY) -> dict[str, float]:
    """Shares of continuations (their pelvis speed over the last window, (B,)) that stopped (below
    ``STOPPED_SPEED``), kept the clip's pace (within ``pace`` x ``clip_speed``) or ran away (above
    ``runaway`` x ``clip_speed``)."""
    v = np.asarray(speeds, np.float64)
    v = v[np.isfinite(v)]
    if not v.size:
        return {"stopped": float("nan"), "at_pace": float("nan"), "runs_away": float("nan")}
    return {"stopped": float((v < STOPPED_SPEED).mean()),
            "at_pace": float(((v >= pace[0] * clip_speed) & (v <= pace[1] * clip_speed)).mean()),
            "runs_away": float((v > runaway * clip_speed).mean())}


def joint_angles_deg(pose_aa) -> np.ndarray:
    """Local rotation angle (deg) of every body joint (1..21) per frame: (T, 21) from axis-angle (T, 22, 3)."""
    return np.degrees(np.linalg.norm(np.asarray(pose_aa, np.float64)[:, 1:], axis=-1))


def unseen_joints(pose_aa, training_max_deg, share: float = UNSEEN_SHARE) -> list[str]:
    """The body joints whose local rotation is larger than anything in the training data
    (``training_max_deg`` (21,): the largest angle per joint there) in more than ``share`` of a
    clip's frames: poses the model never saw, in the order of ``JOINT_NAMES``."""
    beyond = (joint_angles_deg(pose_aa) > np.asarray(training_max_deg)[None]).mean(0)
    return [JOINT_NAMES[j + 1] for j in np.flatnonzero(beyond > share)]


def meets_targets(summary: Mapping[str, float | None], reference: Mapping[str, float | None],
                  speed_tolerance: float = SPEED_TOLERANCE, jitter_factor: float = JITTER_FACTOR,
                  asr_floor: float = ASR_FLOOR) -> dict[str, bool]:
    """The fidelity targets: speed over the last window within ``speed_tolerance`` of the data's,
    jitter (pelvis and feet) within ``jitter_factor`` x the data's, ASR <= max(ASR_FACTOR x the data's, floor)."""
    def ok(x):
        return x is not None and np.isfinite(x)
    sr, jp, jf = (summary.get(k) for k in ("speed_ratio", "jitter_ratio_pelvis", "jitter_ratio_feet"))
    a, ra = summary.get("asr"), reference.get("asr") or 0.0
    return {"speed": ok(sr) and abs(sr - 1.0) <= speed_tolerance,
            "jitter": ok(jp) and ok(jf) and jp <= jitter_factor and jf <= jitter_factor,
            "asr": ok(a) and a <= max(ASR_FACTOR * ra, asr_floor)}
