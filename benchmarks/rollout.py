"""Benchmark: autoregressive rollout latency (batch 1) and throughput (batch 64 / 256).

For the ``paper``-size InContext denoiser (conf/model/incontext.yaml: 13.5 M parameters) and the
``cpu``-size one (the model block of conf/profile/cpu.yaml), randomly initialised (no checkpoint:
the cost does not depend on the weights), at K = 50 and K = 10 denoising steps, with the default
post-processing (re-projection, ground snapping, inertialization) and the licence-free body:

  latency     batch 1: seconds per segment (14 new frames), split into canonicalization,
              denoising and post-processing (the rollout's own per-segment timing, wall clock),
              with 1 and 2 torch threads; median over ``--segments`` segments after one warm-up
              segment. Targets (this 2-core CPU): paper-size K = 50 segment under
              14 / 30 = 0.467 s (faster than real time); K = 10 under 0.1 s.
  throughput  batch 64 and 256: frames per second = B x 14 / segment seconds, with 1 and 2
              threads (``--throughput-threads``); the ratio to the batch-1 throughput (best thread
              count) has the target >= 30x.
  roofline    what bounds that ratio on this machine: the denoiser's FLOPs per forward (counted
              by ``torch.utils.flop_counter``) give the achieved GFLOP/s of every run; the peak is
              the best of a few large float32 matmuls (1024^3) per thread count. A batch-256 run
              can at best reach the peak, so ``ratio_bound = peak / batch-1 GFLOP/s`` is the
              largest throughput ratio this CPU allows; the 30x target assumes batch 1 leaves
              the hardware idle (a GPU), which on 2 CPU cores it does not.

Implementations, measured side by side in the same run (segments of the different
implementations are interleaved, so a change of machine load hits all of them alike):

  reference   the code as before the optimisation: ``nn.TransformerEncoderLayer`` module path
              (``model.fast_inference = False``), rollout under its own ``torch.no_grad``
  fast        the inference fast path (src/primal/models/fast_encoder.py: flat matmuls on
              cached transposed weights, SDPA; same outputs up to float rounding, checked here)
              and ``torch.inference_mode`` around the rollout, as ``primal generate`` runs it
  onnx        the denoiser's graph on ONNX Runtime's CPU provider, float32 (``runtime=onnx``,
              src/primal/models/onnx_runtime.py; same outputs up to float rounding, checked here),
              one session per thread count
  onnx-int8   the same graph with int8 weights (``runtime=onnx-int8``; approximate: its deviation
              from the module is reported)
  bf16        (``--bf16``; approximate, NOT the default anywhere) the fast path with the denoiser
              in bfloat16 (AMX / AVX-512-BF16 matmuls where the CPU has them); states stay float32
              outside the network; the max deviation of x0_hat from float32 is reported

  memory      (``--memory-frames``, default 10,000) the resident memory of each implementation's
              session (the process's RSS before and after building it) and its growth over a
              rollout of that many frames at batch 1 (paper size, K = 2: the per-segment work that
              could leak is the same at any K), measured after its first segment; target < 40 MB

Also reported: the machine (CPU model, cores, load average before and after: other jobs on
shared cores inflate wall-clock numbers), the CPU seconds of this process per batch-1 segment,
which are less sensitive to that load than wall clock, and for each runtime target the floor
the roofline sets (K forwards at the measured matmul peak).
Writes ``reports/benchmarks/rollout.{json,md}`` and prints the Markdown.

  python benchmarks/rollout.py                  # everything (~5-15 min on 2 shared cores)
  python benchmarks/rollout.py --quick          # cpu size, K = 10, fewer segments (~1 min)
  python benchmarks/rollout.py --sizes paper --steps 50 --batches 64 --bf16
"""
from __future__ import annotations

import argparse
import contextlib
import copy
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))  # run from a checkout without installing

import torch  # noqa: E402
import yaml  # noqa: E402
from torch import nn  # noqa: E402

from primal.body.models import MannequinBody  # noqa: E402
from primal.body.rotations import aa_to_mat, yaw_matrix  # noqa: E402
from primal.diffusion.sampler import DDPMSampler  # noqa: E402
from primal.diffusion.schedule import NoiseSchedule  # noqa: E402
from primal.io_utils import write_json, write_text  # noqa: E402
from primal.models.factory import build_denoiser, num_parameters  # noqa: E402
from primal.models.onnx_runtime import RUNTIMES, on_runtime  # noqa: E402
from primal.motion import canonical as cn  # noqa: E402
from primal.motion.layout import FPS  # noqa: E402
from primal.rollout.generator import Rollout, RolloutConfig, RolloutError  # noqa: E402

TARGETS_S = {("paper", 50): 14 / 30, ("paper", 10): 0.1}  # batch-1 segment, end to end
# issue 24's targets for the best runtime (the ONNX ones): K = 50 at most 0.25 s, K = 10 at most 0.05 s
RUNTIME_TARGETS_S = {("paper", 50): 0.25, ("paper", 10): 0.05}
RATIO_TARGET = 30.0  # batch-256 throughput / batch-1 throughput
MEMORY_TARGET_MB = 40.0  # RSS growth over a --memory-frames rollout on a runtime
INT8 = ("onnx-int8",)    # implementations with int8 matmuls: the float32 roofline does not bound them


# --- models --------------------------------------------------------------------------------------
def model_sizes() -> dict[str, dict]:
    """paper: conf/model/incontext.yaml; cpu: the same with conf/profile/cpu.yaml's model block."""
    paper = yaml.safe_load((ROOT / "conf/model/incontext.yaml").read_text())
    cpu_profile = yaml.safe_load((ROOT / "conf/profile/cpu.yaml").read_text())
    keys = ("d_model", "depth", "heads", "ff", "dropout")
    paper = {k: paper[k] for k in keys}
    cpu = {**paper, **{k: v for k, v in (cpu_profile.get("model") or {}).items() if k in keys}}
    return {"paper": paper, "cpu": cpu}


class Bf16Denoiser(nn.Module):
    """A bfloat16 copy of a denoiser behind a float32 interface (approximate; benchmark only)."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.net = copy.deepcopy(model).to(torch.bfloat16).eval()
        self.horizon, self.dim_state = model.horizon, model.dim_state

    def forward(self, x_t, t, seed):
        return self.net(x_t.to(torch.bfloat16), t, seed.to(torch.bfloat16)).float()


def build(size: str, sizes: dict, seed: int = 0) -> nn.Module:
    torch.manual_seed(seed)
    return build_denoiser(kind="incontext", **sizes[size]).eval()


def equivalence(model: nn.Module, bf16: nn.Module | None, runtimes: dict | None = None) -> dict:
    """Max |x0_hat| difference of the fast path (bf16, the ONNX runtimes) from the reference module path."""
    g = torch.Generator().manual_seed(1)
    x = torch.randn(4, model.horizon, model.dim_state, generator=g)
    s = torch.randn(4, model.dim_state, generator=g)
    t = torch.tensor([0, 10, 30, 49])
    with torch.no_grad():
        model.fast_inference = False
        ref = model(x, t, s)
        model.fast_inference = True
        fast = model(x, t, s)
        out = {"fast_max_abs_diff": float((fast - ref).abs().max()), "output_max_abs": float(ref.abs().max())}
        if bf16 is not None:
            out["bf16_max_abs_diff"] = float((bf16(x, t, s) - ref).abs().max())
        for name, net in (runtimes or {}).items():
            out[f"{name}_max_abs_diff"] = float((net(x, t, s) - ref).abs().max())
    return out


def forward_flops(model: nn.Module, b: int) -> int:
    """FLOPs of one denoiser forward at batch ``b`` (matmuls and attention, as torch counts them)."""
    from torch.utils.flop_counter import FlopCounterMode

    x = torch.zeros(b, model.horizon, model.dim_state)
    with torch.no_grad(), FlopCounterMode(display=False) as counter:
        model(x, torch.zeros(b, dtype=torch.long), x[:, 0])
    return int(counter.get_total_flops())


def matmul_peak_gflops(threads: int, n: int = 1024, repeats: int = 5) -> float:
    """Best float32 GFLOP/s of an n x n x n matmul with ``threads`` torch threads."""
    torch.set_num_threads(threads)
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    best = min(_timed(lambda: a @ b) for _ in range(repeats))
    return 2 * n ** 3 / best / 1e9


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


# --- rollouts ------------------------------------------------------------------------------------
def initial_states(body, b: int, seed: int = 0):
    """B standing bodies with random shapes and headings, walking forward at 1 m/s."""
    g = torch.Generator().manual_seed(seed)
    betas = torch.randn(b, 10, generator=g)
    root = yaw_matrix(torch.rand(b, generator=g) * 2 * math.pi)
    pose = aa_to_mat(0.1 * torch.randn(b, 21, 3, generator=g))
    rot = torch.cat([root[:, None], pose], 1)  # (B, 22, 3, 3)
    t0 = torch.zeros(b, 3)
    with torch.no_grad():
        fwd = cn.canonical_frame(body.joints_from_rotmats(betas, t0, rot)).rot[:, :, 2]
    return torch.stack([t0, t0 + fwd / FPS], 1), torch.stack([rot, rot], 1), betas


class Runner:
    """One implementation's rollout over a batch, advanced segment by segment (interleavable)."""

    def __init__(self, name: str, model: nn.Module, body, k: int, b: int, num_segments: int) -> None:
        self.name = name
        self.model = model
        self.fast = name != "reference"
        self.rollout = Rollout(model, DDPMSampler(NoiseSchedule(50)), body, RolloutConfig(num_steps=k))
        transl, rot, betas = initial_states(body, b)
        frames = num_segments * self.rollout.frames_per_segment
        self.it = self.rollout.segments(transl, rot, betas, frames, generator=torch.Generator().manual_seed(0))
        self.records: list[dict] = []

    def context(self):
        if isinstance(self.model, Bf16Denoiser):
            self.model.net.fast_inference = True
        else:
            self.model.fast_inference = self.fast
        return torch.inference_mode() if self.fast else contextlib.nullcontext()

    def step(self, record: bool = True) -> dict:
        with self.context():
            c0, w0 = time.process_time(), time.perf_counter()
            seg = next(self.it)
            c1, w1 = time.process_time(), time.perf_counter()
        tm = seg.timing
        r = {"canonicalize_s": tm.canonicalize, "denoise_s": tm.denoise, "postprocess_s": tm.postprocess,
             "total_s": tm.total, "wall_s": w1 - w0, "cpu_s": c1 - c0, "frames": seg.num_frames}
        if record:
            self.records.append(r)
        return r


def timing_medians(records: list[dict]) -> dict:
    """Median per-segment timings of a configuration's records (and the fastest total)."""
    med = lambda k: statistics.median(r[k] for r in records)  # noqa: E731
    out = {k: med(k) for k in ("canonicalize_s", "denoise_s", "postprocess_s", "total_s", "cpu_s")}
    out["total_min_s"] = min(r["total_s"] for r in records)
    out["segments"] = len(records)
    out["frames_per_segment"] = records[0]["frames"]
    return out


def run_interleaved(runners: list[Runner], segments: int, warmup: int = 1) -> None:
    for _ in range(warmup):
        for r in runners:
            r.step(record=False)
    for _ in range(segments):
        for r in runners:
            r.step()


def rss_mb() -> float:
    """This process's resident memory (Linux: /proc/self/statm; elsewhere the peak from getrusage)."""
    try:
        return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20
    except (OSError, ValueError, IndexError):
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def impl_net(model: nn.Module, impl: str, threads: int, cache: Path):
    """What runs ``model`` for an implementation: the module itself (reference, fast, bf16: see
    :class:`Runner`) or its ONNX graph with a session of ``threads`` threads (graphs under ``cache``)."""
    return on_runtime(model, impl, cache / impl, threads=threads) if impl in RUNTIMES and impl != "torch" else model


def memory_row(model: nn.Module, impl: str, body, frames: int, cache: Path) -> dict:
    """The RSS of ``impl``'s session and its growth over a ``frames``-frame batch-1 rollout (K = 2).
    Random weights can walk the body into a pose without a canonical frame (a RolloutError): the
    rollout then starts again from the initial state, and its frames count on (``restarts``)."""
    before = rss_mb()
    net = impl_net(model, impl, torch.get_num_threads(), cache / "memory")
    session = rss_mb() - before
    runner = Runner(impl, net, body, 2, 1, frames // 14 + 1)
    per_segment = runner.rollout.frames_per_segment
    runner.step(record=False)
    start = rss_mb()
    t0 = time.perf_counter()
    done, restarts = per_segment, 0
    while done < frames:
        try:
            done += runner.step(record=False)["frames"]
        except RolloutError:
            restarts += 1
            runner = Runner(impl, net, body, 2, 1, (frames - done) // per_segment + 1)
        except StopIteration:
            break
    grown = rss_mb() - start
    return {"impl": impl, "frames": frames, "session_mb": session, "rss_start_mb": start, "growth_mb": grown,
            "restarts": restarts, "seconds": time.perf_counter() - t0, "met": grown < MEMORY_TARGET_MB}


def last_level_cache_mb() -> float | None:
    """The size of the CPU's L3 cache (Linux sysfs), or None where it cannot be read."""
    try:
        text = Path("/sys/devices/system/cpu/cpu0/cache/index3/size").read_text().strip()
        return float(text[:-1]) / 1024 if text.endswith("K") else float(text.rstrip("M"))
    except (OSError, ValueError):
        return None


def load() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


# --- main ----------------------------------------------------------------------------------------
def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", default="paper,cpu")
    p.add_argument("--steps", default="50,10", help="K values")
    p.add_argument("--batches", default="64,256", help="throughput batch sizes")
    p.add_argument("--threads", default="1,2", help="torch threads for the batch-1 latency")
    p.add_argument("--throughput-threads", default="1,2", help="torch threads for the throughput runs")
    p.add_argument("--segments", type=int, default=5, help="measured batch-1 segments (after 1 warm-up)")
    p.add_argument("--throughput-segments", type=int, default=1,
                   help="measured segments per throughput run (the cpu size measures at least 2)")
    p.add_argument("--impl", default="reference,fast,onnx,onnx-int8",
                   help="implementations: reference, fast, onnx, onnx-int8 (the onnx ones need the onnx extra)")
    p.add_argument("--bf16", action="store_true", help="also measure the approximate bfloat16 variant")
    p.add_argument("--memory-frames", type=int, default=10_000,
                   help="frames of the memory run of each implementation (paper size, K = 2); 0: none")
    p.add_argument("--quick", action="store_true", help="cpu size, K = 10, 3 segments, batch 64")
    p.add_argument("--out", default=str(ROOT / "reports/benchmarks/rollout.json"))
    a = p.parse_args(argv)
    if a.quick:
        a.sizes, a.steps, a.batches, a.segments, a.memory_frames = "cpu", "10", "64", 3, 0
    sizes_req = [s for s in a.sizes.split(",") if s]
    ks = [int(k) for k in a.steps.split(",") if k]
    batches = [int(b) for b in a.batches.split(",") if b]
    lat_threads = [int(t) for t in a.threads.split(",") if t]
    thr_threads = [int(t) for t in a.throughput_threads.split(",") if t]
    impls = [i for i in a.impl.split(",") if i] + (["bf16"] if a.bf16 else [])
    unknown = set(impls) - {"reference", "fast", "bf16", *RUNTIMES}
    if unknown:
        p.error(f"unknown implementations {sorted(unknown)}")
    cache = Path(tempfile.mkdtemp(prefix="primal-onnx-"))  # the graphs of the random weights

    sizes = model_sizes()
    body = MannequinBody()
    report = {"machine": {"cpu": cpu_model(), "cores": os.cpu_count(), "torch": torch.__version__,
                          "last_level_cache_mb": last_level_cache_mb(),
                          "python": platform.python_version(), "load_before": load(),
                          "mkldnn_bf16": bool(getattr(torch.backends.mkldnn, "is_available", lambda: False)())},
              "settings": {"sizes": {s: sizes[s] for s in sizes_req}, "steps": ks, "batches": batches,
                           "latency_threads": lat_threads, "throughput_threads": thr_threads,
                           "segments": a.segments, "throughput_segments": a.throughput_segments,
                           "implementations": impls, "postprocess": "reproject + snap + inertialize",
                           "clock": "wall (perf_counter); cpu_s = process CPU time"},
              "models": {}, "latency": [], "throughput": [], "ratios": [], "targets": [], "memory": []}
    print(f"# rollout benchmark: {report['machine']['cpu']}, {os.cpu_count()} cores, torch {torch.__version__}, "
          f"load {report['machine']['load_before']}", flush=True)

    for size in sizes_req:
        model = build(size, sizes)
        bf16 = Bf16Denoiser(model) if "bf16" in impls else None
        onnx_impls = [i for i in impls if i in RUNTIMES and i != "torch"]
        eq = equivalence(model, bf16, {i: impl_net(model, i, torch.get_num_threads(), cache) for i in onnx_impls})
        flops = {b: forward_flops(model, b) for b in [1, *batches]}
        report["models"][size] = {"parameters": num_parameters(model), **sizes[size], **eq,
                                  "forward_flops": {str(b): f for b, f in flops.items()}}
        print(f"\n## {size}: {num_parameters(model):,} parameters; fast path max |diff| {eq['fast_max_abs_diff']:.2e}"
              + (f", bf16 max |diff| {eq['bf16_max_abs_diff']:.2e}" if bf16 is not None else "")
              + "".join(f", {i} max |diff| {eq[f'{i}_max_abs_diff']:.2e}" for i in onnx_impls)
              + f" (outputs up to {eq['output_max_abs']:.2f})", flush=True)
        nets = {"reference": model, "fast": model, "bf16": bf16}
        for nt in sorted(set(lat_threads + thr_threads)):
            nets.update({(i, nt): impl_net(model, i, nt, cache) for i in onnx_impls})

        def net_of(impl: str, threads: int):
            return nets[(impl, threads)] if impl in onnx_impls else nets[impl]

        for k in ks:
            for nt in lat_threads:
                torch.set_num_threads(nt)
                runners = [Runner(i, net_of(i, nt), body, k, 1, a.segments + 1) for i in impls]
                run_interleaved(runners, a.segments)
                for r in runners:
                    s = timing_medians(r.records)
                    row = {"size": size, "K": k, "threads": nt, "impl": r.name, "batch": 1, **s,
                           "gflops": k * flops[1] / s["denoise_s"] / 1e9,
                           "frames_per_s": s["frames_per_segment"] / s["total_s"],
                           "x_real_time": (s["frames_per_segment"] / FPS) / s["total_s"]}
                    report["latency"].append(row)
                    print(f"latency  {size:5s} K={k:2d} threads={nt} {r.name:9s}: segment {s['total_s'] * 1e3:8.1f} ms "
                          f"(canon {s['canonicalize_s'] * 1e3:.1f} | denoise {s['denoise_s'] * 1e3:.1f} | "
                          f"post {s['postprocess_s'] * 1e3:.1f}; min {s['total_min_s'] * 1e3:.1f}, "
                          f"cpu {s['cpu_s'] * 1e3:.1f}) = {row['x_real_time']:.2f}x real time", flush=True)
            for b in batches:
                for nt in thr_threads:
                    torch.set_num_threads(nt)
                    nseg = max(a.throughput_segments, 2 if size == "cpu" else 1)
                    runners = [Runner(i, net_of(i, nt), body, k, b, nseg + 1) for i in impls]
                    for r in runners:  # warm-up: one forward at this batch size (not a whole segment)
                        with r.context():
                            net = r.model
                            x = torch.randn(b, net.horizon, net.dim_state)
                            net(x, torch.zeros(b, dtype=torch.long), x[:, 0])
                    run_interleaved(runners, nseg, warmup=0)
                    for r in runners:
                        s = timing_medians(r.records)
                        row = {"size": size, "K": k, "threads": nt, "impl": r.name, "batch": b, **s,
                               "gflops": k * flops[b] / s["denoise_s"] / 1e9,
                               "frames_per_s": b * s["frames_per_segment"] / s["total_s"],
                               "frames_per_cpu_s": b * s["frames_per_segment"] / s["cpu_s"]}
                        report["throughput"].append(row)
                        print(f"through  {size:5s} K={k:2d} threads={nt} {r.name:9s} B={b:3d}: segment "
                              f"{s['total_s']:7.2f} s = {row['frames_per_s']:8.1f} frames/s "
                              f"(cpu {s['cpu_s']:.2f} s)", flush=True)
    if a.memory_frames:
        torch.set_num_threads(max(lat_threads))
        model = build("paper", sizes)
        for impl in (i for i in impls if i != "bf16"):
            row = memory_row(model, impl, body, a.memory_frames, cache)
            report["memory"].append(row)
            print(f"memory   paper K=2 {impl:9s}: session {row['session_mb']:.1f} MB, {a.memory_frames} frames grew "
                  f"{row['growth_mb']:+.1f} MB ({row['seconds']:.0f} s)", flush=True)
            if impl in RUNTIMES:
                report["targets"].append({"what": f"{a.memory_frames}-frame rollout grows < {MEMORY_TARGET_MB:g} MB",
                                          "impl": impl, "measured_mb": row["growth_mb"], "threads": max(lat_threads),
                                          "met": row["met"]})
    peak = {nt: matmul_peak_gflops(nt) for nt in sorted(set(lat_threads + thr_threads))}
    report["machine"]["matmul_peak_gflops"] = {str(nt): g for nt, g in peak.items()}
    torch.set_num_threads(max(lat_threads + thr_threads))
    report["machine"]["load_after"] = load()

    # ratios and targets
    def best_b1(size, k, impl):
        rows = [r for r in report["latency"] if (r["size"], r["K"], r["impl"]) == (size, k, impl)]
        return max(rows, key=lambda r: r["frames_per_s"]) if rows else None

    for r in report["throughput"]:
        b1 = best_b1(r["size"], r["K"], r["impl"])
        same = [x for x in report["latency"] if (x["size"], x["K"], x["impl"], x["threads"]) ==
                (r["size"], r["K"], r["impl"], r["threads"])]
        report["ratios"].append({"size": r["size"], "K": r["K"], "impl": r["impl"], "batch": r["batch"],
                                 "threads": r["threads"],
                                 "vs_best_batch1": r["frames_per_s"] / b1["frames_per_s"] if b1 else None,
                                 "best_batch1_threads": b1["threads"] if b1 else None,
                                 "vs_batch1_same_threads": r["frames_per_s"] / same[0]["frames_per_s"] if same else None,
                                 "fraction_of_peak": r["gflops"] / max(peak.values()),
                                 "ratio_bound": max(peak.values()) / b1["gflops"] if b1 else None})
    for (size, k), limit in TARGETS_S.items():
        for impl in impls:
            b1 = best_b1(size, k, impl)
            if b1 is not None:
                report["targets"].append({"what": f"{size} K={k} batch-1 segment < {limit:.3f} s", "impl": impl,
                                          "measured_s": b1["total_s"], "threads": b1["threads"],
                                          "met": b1["total_s"] < limit})
    for (size, k), limit in RUNTIME_TARGETS_S.items():
        for impl in (i for i in impls if i in RUNTIMES):
            b1 = best_b1(size, k, impl)
            if b1 is not None:
                target = {"what": f"{size} K={k} batch-1 segment <= {limit:.3f} s (runtime)", "impl": impl,
                          "measured_s": b1["total_s"], "threads": b1["threads"], "met": b1["total_s"] <= limit}
                if impl not in INT8:  # the float32 peak does not bound int8 arithmetic
                    floor = k * int(report["models"][size]["forward_flops"]["1"]) / (peak[b1["threads"]] * 1e9)
                    target.update(roofline_floor_s=floor, attainable_here=floor <= limit)
                report["targets"].append(target)
    for q in report["ratios"]:
        if q["batch"] == 256 and q["vs_best_batch1"] is not None:
            report["targets"].append({"what": f"{q['size']} K={q['K']} batch-256 throughput >= {RATIO_TARGET:g}x batch 1",
                                      "impl": q["impl"], "measured_ratio": q["vs_best_batch1"],
                                      "threads": q["threads"], "met": q["vs_best_batch1"] >= RATIO_TARGET,
                                      "ratio_bound": q["ratio_bound"],
                                      "attainable_here": q["ratio_bound"] >= RATIO_TARGET})
    write_json(a.out, report)
    text = markdown(report)
    write_text(Path(a.out).with_suffix(".md"), text)
    print("\n" + text + f"\nwrote {a.out} and {Path(a.out).with_suffix('.md')}")
    return 0


def markdown(rep: dict) -> str:
    """The report's tables (latency, throughput, memory, targets) as Markdown."""
    m = rep["machine"]
    out = ["# Rollout benchmark (`benchmarks/rollout.py`)", "",
           f"Machine: {m['cpu']}, {m['cores']} cores, torch {m['torch']}; load average before {m['load_before']}, "
           f"after {m.get('load_after')}. Random weights (the cost does not depend on them); implementations "
           "interleaved segment by segment.", "",
           "## Batch-1 latency per segment (14 frames), median, wall clock", "",
           "| size | K | threads | impl | canonicalize ms | denoise ms | post-process ms | total ms | CPU ms | x real time | GFLOP/s |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rep["latency"]:
        out.append(f"| {r['size']} | {r['K']} | {r['threads']} | {r['impl']} | {r['canonicalize_s'] * 1e3:.1f} | "
                   f"{r['denoise_s'] * 1e3:.1f} | {r['postprocess_s'] * 1e3:.1f} | {r['total_s'] * 1e3:.1f} | "
                   f"{r['cpu_s'] * 1e3:.1f} | {r['x_real_time']:.2f} | {r['gflops']:.1f} |")
    if rep["throughput"]:
        out += ["", "## Throughput", "",
                "| size | K | batch | threads | impl | segment s | frames/s | x batch-1 (best) | x batch-1 (same threads) "
                "| GFLOP/s | of peak | bound x |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r, q in zip(rep["throughput"], rep["ratios"]):
            same = f"{q['vs_batch1_same_threads']:.1f}" if q["vs_batch1_same_threads"] else "-"
            best = f"{q['vs_best_batch1']:.1f}" if q["vs_best_batch1"] else "-"
            bound = f"{q['ratio_bound']:.1f}" if q["ratio_bound"] else "-"
            out.append(f"| {r['size']} | {r['K']} | {r['batch']} | {r['threads']} | {r['impl']} | {r['total_s']:.2f} | "
                       f"{r['frames_per_s']:.1f} | {best} | {same} | {r['gflops']:.1f} | {q['fraction_of_peak']:.0%} | {bound} |")
    if rep.get("memory"):
        out += ["", "## Memory (paper size, batch 1, K = 2)", "", "| impl | session MB (export and load) | RSS at start MB | frames | growth MB |",
                "|---|---|---|---|---|"]
        out += [f"| {r['impl']} | {r['session_mb']:.1f} | {r['rss_start_mb']:.0f} | {r['frames']} | {r['growth_mb']:+.1f} |"
                for r in rep["memory"]]
    if rep["targets"]:
        out += ["", "## Targets", ""]
        for t in rep["targets"]:
            val = (f"{t['measured_s']:.3f} s" if "measured_s" in t else f"{t['measured_mb']:+.1f} MB" if "measured_mb" in t
                   else f"{t['measured_ratio']:.1f}x")
            bound = (f" (this CPU allows at most {t['ratio_bound']:.1f}x: "
                     f"{'attainable' if t['attainable_here'] else 'not attainable'} here)" if "ratio_bound" in t else
                     f" (roofline floor {t['roofline_floor_s']:.3f} s = K forwards at the float32 matmul peak: "
                     f"{'attainable' if t['attainable_here'] else 'not attainable'} here)"
                     if "roofline_floor_s" in t and t["impl"] not in INT8 else
                     " (int8 matmuls: the float32 roofline floor does not bound them)" if t["impl"] in INT8 else "")
            out.append(f"- {t['what']} [{t['impl']}, {t['threads']} thread(s)]: {val} -> "
                       f"{'MET' if t['met'] else 'missed'}{bound}")
    peaks = ", ".join(f"{g:.0f} GFLOP/s with {nt} thread(s)" for nt, g in m["matmul_peak_gflops"].items())
    out += ["", "## What bounds it", "",
            f"Compute: the matmul peak (float32, 1024^3) is {peaks}; a float32 segment cannot be faster than K "
            "forwards at that peak (the roofline floor of each target above). int8 weights are not bound by it: "
            "their matmuls take 8-bit operands (up to twice the float32 multiply-adds per instruction on AVX2) "
            "and their weights are a quarter of the bytes.", "",
            "| size | parameters | GFLOP per batch-1 forward | weights float32 / int8 (MB) | weight bytes read per "
            "K = 50 segment, float32 / int8 (GB) |", "|---|---:|---:|---:|---:|"]
    for size, info in rep["models"].items():
        n, gf = info["parameters"], int(info["forward_flops"]["1"]) / 1e9
        out.append(f"| {size} | {n / 1e6:.2f} M | {gf:.3f} | {4 * n / 2 ** 20:.1f} / {n / 2 ** 20:.1f} | "
                   f"{50 * 4 * n / 1e9:.2f} / {50 * n / 1e9:.2f} |")
    llc = m.get("last_level_cache_mb")
    out += ["", "Memory traffic: every forward reads all weights once. " + (
        f"This CPU's last-level cache holds {llc:.0f} MB: weights that fit in it are read from the cache on every "
        "forward, larger ones stream from memory on every forward." if llc else
        "The last-level cache size could not be read here."), ""]
    return "\n".join(out)


if __name__ == "__main__":
    sys.exit(main())
