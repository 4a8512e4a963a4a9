"""Benchmark: OpenVINO against ONNX Runtime on the same exported graph (is OpenVINO worth offering?).

The paper-size InContext denoiser (conf/model/incontext.yaml, randomly initialised: the cost does
not depend on the weights), exported once to float32 ONNX exactly as ``runtime=onnx`` exports it
(src/primal/models/onnx_runtime.py). One denoiser forward at batch 1 and 64, with 1 and 2 threads,
on ONNX Runtime's CPU provider (the project's session: dynamic batch) and on OpenVINO's CPU plugin
(the graph reshaped to that batch, float32 inference precision, latency hint), forwards of the two
interleaved so that a change of machine load hits both alike. Reported: median milliseconds per
forward, the ratio ORT / OpenVINO, and the largest |difference| of their outputs. OpenVINO would
be kept as a runtime only if it were at least ``--margin`` times faster in every case (a clear
margin); otherwise the project offers ONNX Runtime alone (docs/models.md#runtimes).

OpenVINO is not a dependency of the project: ``pip install openvino`` first. Without it the script
says so and writes nothing. Writes ``reports/benchmarks/openvino.{json,md}``.

  python benchmarks/openvino_vs_onnxruntime.py                    # ~2 min on 2 cores
  python benchmarks/openvino_vs_onnxruntime.py --batches 1 --forwards 50
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from rollout import ROOT, build, cpu_model, load, model_sizes  # benchmarks/rollout.py (puts src/ on the path)

from primal.io_utils import write_json, write_text  # noqa: E402
from primal.models.onnx_runtime import on_runtime  # noqa: E402


def openvino_request(path: Path, batch: int, threads: int, shapes: dict[str, tuple]):
    """An OpenVINO infer request for the graph at ``path``, reshaped to ``batch``."""
    import openvino as ov

    core = ov.Core()
    model = core.read_model(str(path))
    model.reshape({name: [batch, *shape[1:]] for name, shape in shapes.items()})
    compiled = core.compile_model(model, "CPU", {"INFERENCE_NUM_THREADS": threads, "PERFORMANCE_HINT": "LATENCY",
                                                 "INFERENCE_PRECISION_HINT": "f32"})
    return compiled.create_infer_request()


def inputs_of(model, batch: int, seed: int = 0) -> dict[str, np.ndarray]:
    g = torch.Generator().manual_seed(seed)
    return {"x_t": torch.randn(batch, model.horizon, model.dim_state, generator=g).numpy(),
            "t": torch.randint(0, 50, (batch,), generator=g).numpy(),
            "condition": torch.randn(batch, model.dim_state, generator=g).numpy()}


def case(model, cache: Path, batch: int, threads: int, forwards: int) -> dict:
    """ORT vs OpenVINO for one (batch, threads): interleaved forwards, medians, max difference."""
    feeds = inputs_of(model, batch)
    graph = on_runtime(model, "onnx", cache, threads=threads)  # the project's graph and session
    session = graph.session
    request = openvino_request(graph.path, batch, threads, {k: v.shape for k, v in feeds.items()})

    def ort():
        return session.run(None, feeds)[0]

    def ovino():
        request.infer(feeds)
        return request.get_output_tensor(0).data.copy()

    diff = float(np.abs(ort() - ovino()).max())
    times: dict[str, list[float]] = {"onnxruntime": [], "openvino": []}
    for _ in range(3):  # warm-up
        ort(), ovino()
    for _ in range(forwards):
        for name, fn in (("onnxruntime", ort), ("openvino", ovino)):
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    ms = {k: 1000 * statistics.median(v) for k, v in times.items()}
    return {"batch": batch, "threads": threads, "forwards": forwards, "onnxruntime_ms": ms["onnxruntime"],
            "openvino_ms": ms["openvino"], "speedup": ms["onnxruntime"] / ms["openvino"], "max_abs_diff": diff}


def markdown(rep: dict) -> str:
    lines = ["# OpenVINO against ONNX Runtime (one denoiser forward)", "",
             f"Paper-size InContext ({rep['parameters'] / 1e6:.2f} M parameters, random weights), its float32 ONNX "
             f"graph as `runtime=onnx` exports it. Machine: {rep['cpu']}, {rep['cpu_count']} cores, load average "
             f"{rep['load_before']} before, {rep['load_after']} after; onnxruntime {rep['versions']['onnxruntime']}, "
             f"OpenVINO {rep['versions']['openvino']}.", "",
             "| batch | threads | ONNX Runtime (ms) | OpenVINO (ms) | ORT / OpenVINO | max abs diff |",
             "|---:|---:|---:|---:|---:|---:|"]
    for r in rep["cases"]:
        lines.append(f"| {r['batch']} | {r['threads']} | {r['onnxruntime_ms']:.1f} | {r['openvino_ms']:.1f} | "
                     f"{r['speedup']:.2f}x | {r['max_abs_diff']:.1e} |")
    lines += ["", f"Medians over {rep['cases'][0]['forwards']} interleaved forwards per case (batch 1; fewer at "
              f"larger batches). Verdict: OpenVINO is **{'kept' if rep['kept'] else 'not kept'}** (kept only if at "
              f"least {rep['margin']:.2f}x faster than ONNX Runtime in every case).", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", default="1,64")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--forwards", type=int, default=40, help="timed forwards per case at batch 1 (fewer at larger)")
    ap.add_argument("--margin", type=float, default=1.2, help="how much faster OpenVINO must be to be kept")
    ap.add_argument("--out", default=str(ROOT / "reports/benchmarks/openvino.json"))
    args = ap.parse_args(argv)
    try:
        import onnxruntime
        import openvino
    except ImportError as e:
        print(f"benchmarks/openvino_vs_onnxruntime.py: {e.name} is not installed (pip install openvino): nothing measured",
              file=sys.stderr)
        return 0
    model = build("paper", model_sizes())
    before = load()
    with tempfile.TemporaryDirectory() as tmp:
        cases = [case(model, Path(tmp), b, th, max(5, args.forwards // max(1, b // 8)))
                 for b in (int(x) for x in args.batches.split(","))
                 for th in (int(x) for x in args.threads.split(","))]
    for c in cases:
        print(f"batch {c['batch']:3d}, {c['threads']} threads: ORT {c['onnxruntime_ms']:.1f} ms, "
              f"OpenVINO {c['openvino_ms']:.1f} ms ({c['speedup']:.2f}x), max diff {c['max_abs_diff']:.1e}", flush=True)
    rep = {"benchmark": "openvino", "cpu": cpu_model(), "cpu_count": os.cpu_count(),
           "load_before": before, "load_after": load(), "parameters": sum(p.numel() for p in model.parameters()),
           "versions": {"onnxruntime": onnxruntime.__version__, "openvino": openvino.__version__},
           "margin": args.margin, "cases": cases, "kept": all(c["speedup"] >= args.margin for c in cases)}
    out = Path(args.out)
    write_json(out, rep)
    write_text(out.with_suffix(".md"), markdown(rep))
    print(markdown(rep))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
