"""The per-frame driving signals of a planned sequence: speeds, headings, gait phase and amplitude
(from a per-subject stride calibration), weight shifts, idle noise and jump overlays."""
from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from primal.data.synthetic.common import _DEG, GRAVITY, Segment
from primal.data.synthetic.gait import S_RUN, S_WALK
from primal.data.synthetic.pose import _JUMP_CHANNELS, _Controls, _pose, _Style, _zero_controls
from primal.data.synthetic.posture import sample_posture


# --------------------------------------------------------------------------------------------
# Stride calibration: how far one gait cycle carries the body, per amplitude and walk/run blend

_A_GRID = np.linspace(0.0, 2.0, 13)
_G_GRID = np.linspace(0.0, 1.0, 3)
_CAL_SAMPLES = 72


def _calibrate(rest: np.ndarray, style: _Style) -> np.ndarray:
    """(len(_G_GRID), len(_A_GRID)) ground distance covered by the pinned feet in one cycle (m)."""
    na, ng, m = len(_A_GRID), len(_G_GRID), _CAL_SAMPLES + 1
    gg, aa, pp = np.meshgrid(_G_GRID, _A_GRID, np.arange(m) / _CAL_SAMPLES, indexing="ij")
    c = _zero_controls(gg.size)
    c.p_left, c.p_right = pp.ravel() % 1.0, (pp.ravel() + 0.5) % 1.0
    c.amp, c.run = aa.ravel(), gg.ravel()
    posed = _pose(c, style, rest)
    pin = posed.joints[:, (10, 11), 2].reshape(ng, na, m, 2)               # forward (+z) of each foot
    wt = posed.weight.reshape(ng, na, m, 2)
    gr = posed.contact.any(1).reshape(ng, na, m)
    w = wt[:, :, 1:]
    dz = -(w * (pin[:, :, 1:] - pin[:, :, :-1])).sum(-1)
    dz = np.where(gr[:, :, 1:] & gr[:, :, :-1], dz, 0.0)          # stance only: flights go at the set speed
    dist = np.maximum(dz.sum(-1), 0.0)
    dist[:, 0] = 0.0
    return np.maximum.accumulate(dist + 1e-6 * np.arange(na), axis=1)      # strictly increasing in amp


def _cadence(v: np.ndarray, g: np.ndarray, style: _Style) -> np.ndarray:
    """Nominal stride frequency (Hz): walking 0.5 + 0.33 v (84-131 steps/min over 0.6-1.8 m/s),
    running 1.15 + 0.09 v (~165-180 steps/min over 2.5-4 m/s)."""
    return style.cadence * ((1.0 - g) * (0.5 + 0.33 * v) + g * (1.15 + 0.09 * v))


def _amplitude(v: np.ndarray, g: np.ndarray, table: np.ndarray, style: _Style) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame gait amplitude and stride frequency that cover ``v`` m/s with the subject's legs.

    In a running flight the body travels at the requested speed, so the stance part of a stride
    only has to cover the fraction 1 - 2 * flight of it."""
    s = S_WALK * (1.0 - g) + S_RUN * g
    flight = np.maximum(0.0, 0.5 - s)
    gi = g * (len(_G_GRID) - 1)
    i0 = np.clip(np.floor(gi).astype(int), 0, len(_G_GRID) - 2)
    lam = (gi - i0)[:, None]
    rows = (1.0 - lam) * table[i0] + lam * table[i0 + 1]                  # (T, A)
    f = _cadence(v, g, style)
    ground_v = v * (1.0 - 2.0 * flight)
    f = np.maximum(f, ground_v / rows[:, -1])                             # legs at their longest: step faster
    stride = ground_v / f
    k = np.clip((rows < stride[:, None]).sum(1), 1, len(_A_GRID) - 1)
    d0, d1 = rows[np.arange(len(v)), k - 1], rows[np.arange(len(v)), k]
    a = _A_GRID[k - 1] + (stride - d0) / (d1 - d0) * (_A_GRID[1] - _A_GRID[0])
    return np.clip(a, 0.0, _A_GRID[-1]), f


# --------------------------------------------------------------------------------------------
# Control signals of a planned sequence

def _noise(rng: np.random.Generator, t: np.ndarray, channels: int, fmin=0.05, fmax=0.35, terms=3) -> np.ndarray:
    """(T, channels) smooth random signals in [-1, 1]: sums of slow sinusoids."""
    f = rng.uniform(fmin, fmax, (channels, terms))
    ph = rng.uniform(0.0, 2 * np.pi, (channels, terms))
    amp = rng.uniform(0.3, 1.0, (channels, terms))
    amp /= amp.sum(1, keepdims=True)
    return np.einsum("ck,tck->tc", amp, np.sin(2 * np.pi * f[None] * t[:, None, None] + ph[None]))


def _jump_overlay(t: np.ndarray, seg: Segment, depth: float) -> dict[str, np.ndarray]:
    """Keyframed jump channels (deg) over the segment, piecewise linear then lightly smoothed."""
    t0 = seg.start + 0.25
    t1 = t0 + 0.45
    t2 = seg.takeoff
    tf = seg.flight_time
    keys = np.array([t0, t1, t2, t2 + 0.5 * tf, seg.landing, seg.landing + 0.25, seg.landing + 0.85])
    table = {  # standing, crouch, take-off, apex, landing, absorb, standing
        "root_pitch": (0, 25 * depth, 5, 8, 8, 20, 0),
        "hip": (0, 45 * depth, -5, 30, 20, 40, 0),
        "knee": (0, 105 * depth, 3, 50, 20, 75, 0),
        "foot": (0, 0, -35, -15, -5, 0, 0),
        "shoulder": (0, -45, 140, 120, 60, 10, 0),
        "elbow": (0, 25, 10, 15, 20, 25, 0),
        "spine": (0, 10 * depth, 0, 3, 5, 10, 0),
    }
    return {k: np.interp(t, keys, np.asarray(v, dtype=np.float64), left=0.0, right=0.0) for k, v in table.items()}


def _controls(segs: list[Segment], fps: float, n: int, rng: np.random.Generator, rest: np.ndarray,
              style: _Style, table: np.ndarray) -> _Controls:
    t = np.arange(n) / fps
    sig = lambda sec: sec * fps  # noqa: E731
    v_t, w_t, g_t, u_t, b_t = (np.zeros(n) for _ in range(5))
    for seg in segs:
        m = (t >= seg.start) & (t < seg.end)
        v_t[m] = seg.speed
        b_t[m] = 1.0 if seg.backward else 0.0
        w_t[m] = seg.yaw_rate * _DEG
        g_t[m] = 1.0 if seg.type == "run" else 0.0
        u_t[m] = 1.0 if seg.type in ("idle", "jump") else 0.0
    v = np.maximum(gaussian_filter1d(v_t, sig(0.35), mode="nearest"), 0.0)
    g = np.clip(gaussian_filter1d(g_t, sig(0.25), mode="nearest"), 0.0, 1.0)
    u = np.clip(gaussian_filter1d(u_t, sig(0.3), mode="nearest"), 0.0, 1.0)
    u = np.where(u > 0.995, 1.0, np.where(u < 0.005, 0.0, u))
    omega = gaussian_filter1d(w_t, sig(0.4), mode="nearest") * np.clip(v / 0.6, 0.0, 1.0)
    heading = rng.uniform(0.0, 2 * np.pi) + np.cumsum(omega) / fps
    lean = -np.arctan(v * omega / GRAVITY)
    # to speed up, the body leans ahead of the feet (to slow down, behind them) by the pendulum's angle
    # atan(a / g); the trunk, about half the mass, takes it over legs that stay upright, so it leans about
    # twice that. A walk's pose then says whether it is speeding up or slowing down
    # (docs/data.md#activity-scripts)
    direction = np.where(gaussian_filter1d(b_t, sig(0.35), mode="nearest") > 0.5, -1.0, 1.0)
    pitch = 2.0 * np.arctan(np.gradient(direction * v) * fps / GRAVITY)

    # leaning into a turn puts the feet outside the pelvis' circle; rotating about the pelvis then
    # costs omega * lateral offset of ground speed, which the legs make up by striding longer
    pelvis_h = float(rest[0, 1] - rest[(10, 11), 1].mean())
    amp, freq = _amplitude(v * (1.0 + pelvis_h * omega ** 2 / GRAVITY), g, table, style)
    # backwards the phase runs down (``direction``); it turns round where the (smoothed) plan is half
    # backwards, which plans put inside a standstill (the legs are still there)
    phase = rng.uniform(0.0, 1.0) + np.cumsum(direction * freq) / fps

    # weight shifts: random targets every 2-5 s, smoothed
    shift_t = np.zeros(n)
    k, cur = 0, 0.0
    while k < n:
        length = int(rng.uniform(2.0, 5.0) * fps)
        shift_t[k:k + length] = cur
        cur = float(rng.uniform(-0.9, 0.9))
        k += length
    shift = gaussian_filter1d(shift_t, sig(0.6), mode="nearest")

    jump = {ch: np.zeros(n) for ch in _JUMP_CHANNELS}
    airborne = np.zeros(n, bool)
    v_air = np.stack([v * np.sin(heading), v * np.cos(heading)], 1)       # running flight: requested speed
    quiet = np.zeros(n)
    for seg in segs:
        if seg.type != "jump":
            continue
        ov = _jump_overlay(t, seg, depth=float(rng.uniform(0.6, 1.3)))
        for ch in _JUMP_CHANNELS:
            jump[ch] = jump[ch] + ov[ch]
        fly = (t >= seg.takeoff) & (t < seg.landing)
        airborne |= fly
        vj = seg.jump_distance / seg.flight_time
        v_air[fly] = np.stack([vj * np.sin(heading[fly]), vj * np.cos(heading[fly])], 1)
        quiet[(t >= seg.start) & (t < seg.end)] = 1.0
    quiet = np.clip(gaussian_filter1d(quiet, sig(0.3), mode="nearest") * 1.5, 0.0, 1.0)
    shift = shift * (1.0 - quiet)

    return _Controls(p_left=phase % 1.0, p_right=(phase + 0.5) % 1.0, amp=amp, run=g, idle=u, heading=heading,
                     speed=direction * v, lean_roll=lean, lean_pitch=pitch, shift=shift, noise=_noise(rng, t, 10), jump=jump,
                     airborne=airborne, v_air=v_air,
                     turn_lead=omega * 0.5 * (S_WALK * (1.0 - g) + S_RUN * g) / np.maximum(freq, 1e-3),
                     direction=direction,
                     posture=sample_posture(rng, n, fps, legs=not any(sg.type == "jump" for sg in segs)))
