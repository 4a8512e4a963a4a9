"""Activity scripts: the timed segments (idle, walk, turn, run, jump) of each kind of sequence."""
from __future__ import annotations

import numpy as np
from scipy.special import ndtri

from primal.data.synthetic.common import KINDS, Segment


# --------------------------------------------------------------------------------------------
# Plans: timed segments per kind of sequence

def _fit(items: list[tuple], seconds: float, min_flex: float = 2.5) -> list[tuple[str, float, dict]]:
    """Lay out items (type, fixed_seconds | None, weight, params, optional) over ``seconds``.

    Fixed items keep their length, flexible ones share the rest by weight; optional flexible items
    are dropped from the end while they would get less than ``min_flex`` seconds each."""
    items = list(items)
    while True:
        fixed = sum(it[1] for it in items if it[1] is not None)
        flex = [it for it in items if it[1] is None]
        wsum = sum(it[2] for it in flex) or 1.0
        rest = seconds - fixed
        short = [it for it in flex if rest * it[2] / wsum < min_flex]
        optional = [i for i, it in enumerate(items) if it[4]]
        if (short or rest < 0) and optional:
            items.pop(optional[-1])
            continue
        break
    if rest < 0:  # only required items left and still too long: shrink the fixed ones, drop the rest
        scale = seconds / fixed
        return [(it[0], it[1] * scale, it[3]) for it in items if it[1] is not None]
    return [(it[0], it[1] if it[1] is not None else rest * it[2] / wsum, it[3]) for it in items]


def _jump_length(flight: float) -> float:
    """Seconds of a jump segment (lead-in, crouch, push, flight, absorb, recover, settle)."""
    return 0.25 + 0.45 + 0.22 + flight + 0.25 + 0.6 + 0.2


WALK = (0.5, 2.0)    # m/s: the walking paces
BRISK = (1.2, 2.0)   # the walks of sequences that also run (people break into a run from a brisk walk)
RUN = (2.2, 4.5)
STOP_AND_GO = 0.7    # the share of walking scripts that stop mid-way and set off forward again,
STOP_AND_GO_SECONDS = 15.0  # among those this long (a shorter one has no room for two walks and a stop)


class _Pace:
    """One gait's speeds over a sequence: a pace drawn once (uniform in ``[lo, hi]``), every later segment
    within a few percent of the one before (log-normal, sigma ``drift``), and a fresh pace with probability
    ``renew``. People keep their pace for a while; independent draws per segment made the corpus double
    its walking speed within 8 s in a fifth of its steady walks (docs/data.md#activity-scripts). Each speed
    takes one uniform draw of ``rng``, as an independent draw did, so the rest of the script is unchanged."""

    def __init__(self, rng: np.random.Generator, lo: float, hi: float, drift: float = 0.1, renew: float = 0.15):
        self.rng, self.lo, self.hi, self.drift, self.renew = rng, lo, hi, drift, renew
        self.speed: float | None = None

    def __call__(self) -> float:
        u = float(self.rng.uniform())
        if self.speed is None or u < self.renew:
            fresh = u if self.speed is None else u / self.renew
            self.speed = self.lo + fresh * (self.hi - self.lo)
        else:
            step = self.drift * float(ndtri((u - self.renew) / (1.0 - self.renew)))
            self.speed = float(np.clip(self.speed * np.exp(step), self.lo, self.hi))
        return self.speed


def _plan(kind: str, seconds: float, rng: np.random.Generator) -> list[Segment]:
    walk_v = _Pace(rng, *(BRISK if kind in ("run", "mixed") else WALK))
    run_v = _Pace(rng, *RUN)
    turn = lambda lo, hi: float(rng.choice([-1, 1]) * rng.uniform(lo, hi))  # noqa: E731
    idle = lambda lo, hi: ("idle", float(rng.uniform(lo, hi)), 0, {}, False)  # noqa: E731

    def jump(optional=False):
        t = float(rng.uniform(0.38, 0.55))
        return ("jump", _jump_length(t), 0, {"flight_time": t, "jump_distance": float(rng.uniform(0.0, 0.9))},
                optional)

    def backwards() -> list[tuple]:
        """A standstill, some steps backwards, a standstill (the gait turns round standing), or nothing."""
        if rng.uniform() > 0.4:
            return []
        return [idle(0.8, 1.4), ("walk", None, 0.4, {"speed": float(rng.uniform(0.4, 1.0)), "backward": True}, True),
                idle(0.8, 1.4)]

    def stop_and_go() -> list[tuple]:
        """A standstill mid-script and a forward walk at the sequence's pace (people stop and set off again at
        any moment, not only at a sequence's opening), or nothing."""
        if seconds < STOP_AND_GO_SECONDS or rng.uniform() > STOP_AND_GO:
            return []
        return [idle(0.8, 2.5), ("walk", None, 1.0, {"speed": walk_v()}, True)]

    if kind == "walk":
        items = [idle(0.5, 2.5), ("walk", None, 1.0, {"speed": walk_v()}, False), *stop_and_go(),
                 ("walk", None, 1.0, {"speed": walk_v(), "yaw_rate": turn(10, 60)}, True), *backwards(),
                 ("walk", None, 1.0, {"speed": walk_v()}, True), idle(0.8, 2.0)]
    elif kind == "run":
        items = [idle(0.6, 1.5), ("walk", None, 0.5, {"speed": walk_v()}, True),
                 ("run", None, 1.0, {"speed": run_v()}, False),
                 ("run", None, 1.0, {"speed": run_v(), "yaw_rate": turn(5, 40)}, True),
                 ("walk", None, 0.5, {"speed": walk_v()}, True), *stop_and_go(), idle(0.8, 2.0)]
    elif kind == "turn":
        v = walk_v()
        sign = float(rng.choice([-1, 1]))
        items = [idle(0.6, 1.5), ("walk", None, 1.0, {"speed": v, "yaw_rate": sign * rng.uniform(20, 90)}, False),
                 *stop_and_go(),
                 ("walk", None, 1.0, {"speed": walk_v(), "yaw_rate": -sign * rng.uniform(20, 90)}, True),
                 *backwards(), ("walk", None, 1.0, {"speed": walk_v(), "yaw_rate": turn(0, 30)}, True),
                 idle(0.8, 2.0)]
    elif kind == "idle":
        items = [("idle", None, 1.0, {}, False),
                 ("walk", None, 0.5, {"speed": float(rng.uniform(0.4, 1.0)), "yaw_rate": turn(0, 60)}, True),
                 ("idle", None, 1.0, {}, True), *backwards(), ("idle", None, 0.5, {}, True)]
    elif kind == "jump":
        items = [idle(0.6, 1.2), jump()]
        total = sum(it[1] for it in items)
        while True:
            gap, nxt = idle(0.8, 1.6), jump(optional=True)
            if total + gap[1] + nxt[1] + 1.0 > seconds:
                break
            items += [gap, nxt]
            total += gap[1] + nxt[1]
        items.append(("idle", None, 1.0, {}, False))
    elif kind == "mixed":
        items = [idle(0.5, 1.5), ("walk", None, 1.0, {"speed": walk_v()}, False), *stop_and_go(),
                 ("walk", None, 1.0, {"speed": walk_v(), "yaw_rate": turn(10, 70)}, True),
                 ("run", None, 1.0, {"speed": run_v()}, True),
                 ("walk", None, 0.6, {"speed": walk_v()}, True), idle(1.0, 1.8), jump(optional=True),
                 *backwards(), idle(1.0, 1.5)]
    else:
        raise ValueError(f"unknown synthetic sequence kind {kind!r}; known: {', '.join(KINDS)}")
    laid = _fit(items, seconds, min_flex=2.5 if kind != "jump" else 0.8)
    segs, t = [], 0.0
    for typ, dur, params in laid:
        seg = Segment(typ, t, t + dur, **params)
        if typ == "jump":
            seg.takeoff = t + 0.25 + 0.45 + 0.22
            seg.landing = seg.takeoff + seg.flight_time
        segs.append(seg)
        t += dur
    segs[-1].end = seconds
    return segs
