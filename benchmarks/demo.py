"""Benchmark: the live demo's streaming (no browser): segment compute time, real-time factor and
control-to-motion latency, for the ``cpu`` and ``paper`` InContext sizes at K = 10 and 50, on each
implementation (``--impl``: the torch reference and fast path, ONNX Runtime float32 and int8, as
``primal demo runtime=``) and thread count (``--threads``; the demo's default on a CPU is 1).

Each run is the demo's own producer / player pair (src/primal/demo/stream.py: the producer runs
``Rollout.segments`` ahead of playback into the frame buffer, the player pops one frame per 1/30 s
in real time) for ``--seconds`` of wall clock, with random weights (the cost does not depend on
them), CBG steering on (projection goals, the demo's default weights) and all post-processing.
The implementations of one (size, K, threads) run one after another, so a change of load hits
them alike. A control thread makes a random change every 0.4-1.0 s
(direction, speed, or an impulse button); the latency of each is the time from the control call
to the first played frame of the first segment generated with it (``Controls.latencies``). Runs
re-plan on every control (the demo's default, ``replan``); the ``--grid-steps`` K values are also
run without re-planning (a control waits for the segments already buffered), for comparison.

  segment        median / p95 wall seconds per segment (14 new frames = 0.467 s of motion)
  real time      0.467 s / median segment (> 1: faster than real time)
  stalls         player ticks with no frame ready (the demo's "behind real time" warning)
  latency        p50 / p95 over the controls of the run (first 2 s excluded: warm-up)

Targets (this 2-core CPU): the cpu and the paper model at K = 10 faster than real time
with p95 control latency under 0.6 s; the paper model at K = 50 the same, and (``--long-seconds``)
no stall over two minutes on the implementation and thread count that ran it fastest.
Writes reports/benchmarks/demo.{json,md}.

  python benchmarks/demo.py                       # 26 runs of 10 s and one of 120 s (~7 min)
  python benchmarks/demo.py --sizes cpu --steps 10 --impl fast --threads 1 --seconds 5 --long-seconds 0
"""
from __future__ import annotations

import argparse
import os
import platform
import random
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import torch  # noqa: E402

from primal.body.models import MannequinBody  # noqa: E402
from primal.demo.controls import Controls, Settings  # noqa: E402
from primal.demo.stream import Player, Producer, Stats  # noqa: E402
from primal.diffusion.sampler import DDPMSampler  # noqa: E402
from primal.diffusion.schedule import NoiseSchedule  # noqa: E402
from primal.io_utils import write_json, write_text  # noqa: E402
from primal.models.factory import num_parameters  # noqa: E402
from primal.rollout.generator import Rollout, RolloutConfig  # noqa: E402
from primal.models.onnx_runtime import RUNTIMES  # noqa: E402
from primal.rollout.impulses import load_impulses  # noqa: E402
from rollout import build, cpu_model, impl_net, initial_states, load, model_sizes  # noqa: E402  (benchmarks/rollout.py)

FPS = 30.0
LATENCY_TARGET_S = 0.6
WARMUP_S = 2.0


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))] if xs else float("nan")


def run(model, body, k: int, seconds: float, seed: int = 0, replan: bool = True) -> dict:
    """One live producer/player run with random controls; returns its measurements. ``model``: the
    module (its ``fast_inference`` as set) or its graph on a runtime."""
    rollout = Rollout(model, DDPMSampler(NoiseSchedule(50)), body, RolloutConfig(num_steps=k))
    init = initial_states(body, 1)
    controls = Controls(load_impulses(ROOT / "conf/control/impulses.yaml"),
                        Settings(steer=True, speed=1.0, num_steps=k))
    stats = Stats()
    producer = Producer(rollout, controls, lambda epoch: init, stats=stats, seed=seed, replan=replan)
    player = Player(producer.buffer, controls, stats)
    rng = random.Random(seed)
    stop = threading.Event()
    t0 = time.perf_counter()

    def steer():
        while not stop.wait(rng.uniform(0.4, 1.0)):
            r = rng.random()
            if r < 0.4:
                controls.update(direction=rng.uniform(-180, 180))
            elif r < 0.7:
                controls.update(speed=rng.uniform(0.5, 2.0))
            else:
                controls.kick(rng.choice(sorted(controls.impulses)))

    steerer = threading.Thread(target=steer, daemon=True)
    cpu0 = time.process_time()
    producer.start()
    player.start()
    steerer.start()
    time.sleep(seconds)
    stop.set()
    player.stop()
    producer.stop()
    steerer.join()
    cpu = time.process_time() - cpu0
    compute = list(stats.compute)[2:] or list(stats.compute)  # first segments: warm-up
    lat = [e.latency for e in controls.events if e.latency is not None and e.t - t0 > WARMUP_S]
    med = statistics.median(compute)
    return {"K": k, "replan": replan, "re_plans": producer.splices, "cancelled": producer.cancels,
            "seconds": seconds, "segments": len(stats.compute), "frames_played": stats.played,
            "segment_median_s": med, "segment_p95_s": pct(compute, 0.95),
            "x_real_time": (14 / FPS) / med, "stalls": stats.underflows,
            "controls": len(lat), "latency_p50_s": pct(lat, 0.5), "latency_p95_s": pct(lat, 0.95),
            "latency_max_s": max(lat) if lat else float("nan"), "ahead_frames_end": producer.ahead_frames(),
            "process_cpu_s": cpu}


def markdown(report: dict) -> str:
    m = report["machine"]
    lines = ["# Demo streaming benchmark (`benchmarks/demo.py`)", "",
             f"Machine: {m['cpu']}, {m['cores']} cores, torch {m['torch']}; load average "
             f"before {m['load_before']}, after {m['load_after']}. {report['note']}", "",
             "| model | parameters | K | impl | threads | re-plan | seconds | segment median (p95) | real time | stalls | "
             "controls | cancelled | latency p50 | latency p95 | target |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in report["runs"]:
        lines.append(f"| {r['size']} | {r['parameters'] / 1e6:.2f} M | {r['K']} | {r['impl']} | {r['threads']} | "
                     f"{'yes' if r['replan'] else 'no'} | {r['seconds']:g} | {r['segment_median_s'] * 1e3:.0f} ms "
                     f"({r['segment_p95_s'] * 1e3:.0f} ms) | {r['x_real_time']:.2f}x | {r['stalls']} | {r['controls']} | "
                     f"{r.get('cancelled', 0)} | "
                     f"{r['latency_p50_s']:.2f} s | {r['latency_p95_s']:.2f} s | {r['target']} |")
    lines += ["", "Segment = 14 new frames (0.467 s of motion); real time = 0.467 s / median segment; stalls = "
              "player ticks (1/30 s) with no frame ready; latency = control call -> first played frame generated "
              "with it; re-plan = the buffered frames after `ahead` are dropped and regenerated from there on a control "
              "(the demo's default); cancelled = segments a control cancelled while they were being generated "
              "(src/primal/demo/stream.py); impl: `reference` / `fast` = torch without / with the inference fast path, "
              "`onnx` / `onnx-int8` = `primal demo runtime=onnx` / `runtime=onnx-int8`. Targets: faster than real time "
              f"and p95 latency < {LATENCY_TARGET_S:g} s (K = 10, both sizes; paper K = 50), and for paper K = 50 no stall "
              "over the long run of its fastest implementation and thread count.", ""]
    return "\n".join(lines)


def target(r: dict) -> str:
    """A run's verdict: met / missed for the targets above, (comparison) for runs without re-planning."""
    if not r["replan"]:
        return "(comparison)"
    ok = r["x_real_time"] > 1 and r["latency_p95_s"] < LATENCY_TARGET_S
    if r.get("long"):
        ok = ok and r["stalls"] == 0
    return "met" if ok else "missed"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", default="cpu,paper")
    p.add_argument("--steps", default="10,50")
    p.add_argument("--impl", default="fast,onnx,onnx-int8", help="reference, fast, onnx, onnx-int8")
    p.add_argument("--threads", default="1,2", help="torch / ONNX Runtime threads of the rollout")
    p.add_argument("--seconds", type=float, default=10.0, help="wall seconds per run")
    p.add_argument("--grid-steps", default="10", help="K values also run without re-planning (comparison, fast path, 1 thread)")
    p.add_argument("--long-seconds", type=float, default=120.0,
                   help="the paper K = 50 run again this long on its fastest implementation (0: none)")
    p.add_argument("--out", default=str(ROOT / "reports/benchmarks/demo.json"))
    a = p.parse_args(argv)
    impls = [i for i in a.impl.split(",") if i]
    if set(impls) - {"reference", "fast", *RUNTIMES} or "torch" in impls:
        p.error(f"unknown implementations in {impls}: reference, fast, onnx, onnx-int8")
    threads = [int(t) for t in a.threads.split(",") if t]
    sizes = model_sizes()
    body = MannequinBody()
    cache = Path(tempfile.mkdtemp(prefix="primal-onnx-"))  # the graphs of the random weights
    report = {"machine": {"cpu": cpu_model(), "cores": os.cpu_count(), "torch": torch.__version__,
                          "python": platform.python_version(), "load_before": load()},
              "settings": {"seconds": a.seconds, "long_seconds": a.long_seconds, "implementations": impls,
                           "threads": threads, "controls": "random every 0.4-1.0 s",
                           "warmup_s": WARMUP_S, "ahead": "auto", "postprocess": "reproject + snap + inertialize",
                           "guidance": "projection, speed/direction goals"},
              "runs": []}
    print(f"# demo benchmark: {report['machine']['cpu']}, {os.cpu_count()} cores, load {report['machine']['load_before']}",
          flush=True)

    def measure(size, model, impl, nt, k, seconds, replan=True, long=False):
        torch.set_num_threads(nt)
        model.fast_inference = impl != "reference"
        net = impl_net(model, impl, nt, cache / str(nt))
        r = {"size": size, "parameters": num_parameters(model), "impl": impl, "threads": nt, "long": long,
             **run(net, body, k, seconds, replan=replan)}
        r["target"] = target(r)
        report["runs"].append(r)
        print(f"{size:5s} K={k:2d} {impl:9s} threads={nt} replan={'yes' if replan else 'no '} {seconds:g} s: segment "
              f"{r['segment_median_s'] * 1e3:6.0f} ms (p95 {r['segment_p95_s'] * 1e3:.0f}) = {r['x_real_time']:.2f}x "
              f"real time, {r['stalls']} stalls, latency p50 {r['latency_p50_s']:.2f} s p95 {r['latency_p95_s']:.2f} s "
              f"over {r['controls']} controls -> {r['target']}", flush=True)
        return r

    for size in [s for s in a.sizes.split(",") if s]:
        model = build(size, sizes)
        for k in [int(x) for x in a.steps.split(",") if x]:
            runs = [measure(size, model, impl, nt, k, a.seconds) for nt in threads for impl in impls]
            if size == "paper" and k == 50 and a.long_seconds > 0:
                best = max(runs, key=lambda r: r["x_real_time"])
                measure(size, model, best["impl"], best["threads"], k, a.long_seconds, long=True)
        for k in [int(x) for x in a.grid_steps.split(",") if x]:
            measure(size, model, "fast", 1, k, a.seconds, replan=False)
    torch.set_num_threads(1)
    report["machine"]["load_after"] = load()
    busy = max(report["machine"]["load_before"][0], report["machine"]["load_after"][0]) > 0.5 * (os.cpu_count() or 1)
    report["note"] = ("Other jobs shared the cores during this run (see the load averages): wall-clock numbers are "
                      "inflated accordingly; rerun on an idle machine for absolute values." if busy else
                      "The machine was otherwise idle (load averages above: the benchmark's own threads included).")
    write_json(a.out, report)
    write_text(Path(a.out).with_suffix(".md"), markdown(report))
    print(f"wrote {a.out} and {Path(a.out).with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
