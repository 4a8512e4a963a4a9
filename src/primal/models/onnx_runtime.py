"""Run a trained denoiser on ONNX Runtime's CPU execution provider, with float32 or int8 weights.

The PyTorch module stays the one source of truth: its graph is exported from it (a dynamic batch
axis on every input and output) and run in its place, called exactly like it (``x_t, t, condition``
-> ``x0_hat``); every other attribute (``horizon``, ``normalizer``, ...) is the module's. Runtimes:

- ``torch``: the module itself (the default everywhere);
- ``onnx``: the float32 graph;
- ``onnx-int8``: the same graph with int8 weights (onnxruntime's dynamic quantization;
  activations are quantized per call) in the transformer body only: the weight matrices of the
  blocks' attention and feed-forward layers (:func:`int8_nodes`). The paths that carry the
  condition (timestep and seed embeddings, AdaLN modulation) and the state's input and output
  projections stay float32: quantized, they double the error of x0_hat (3.6 % against 1.9 %
  relative RMS on the cpu InContext) for no measurable speed.

Graphs are cached beside the checkpoint, in ``<checkpoint dir>/.onnx/`` (``.dvcignore``d, so a
DVC output stays unchanged), one file per (part, runtime), named by and carrying (model metadata
``primal.key``) a key of the sha256 of the weights it was exported from (the checkpoint's EMA or raw
weights: another checkpoint, or the other weights of the same one, is another key), the part, the
runtime, the opset and the torch and onnxruntime versions. A cached graph is used only if it loads, carries its key
and has the expected input names; otherwise it is rebuilt (one line says why), written atomically.
Loading a graph reads protobuf, never pickle.
"""
from __future__ import annotations

import hashlib
import sys
import warnings
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn

from primal.io_utils import atomic_path
from primal.models.fast_encoder import FastEncoder

RUNTIMES = ("torch", "onnx", "onnx-int8")
OPSET = 17
KEY_PROP = "primal.key"
GRAPH_FORMAT = 2  # how graphs are exported and quantized: part of the cache key (2: traced fast path, body int8)
# modules whose layers onnx-int8 keeps float32 (node names carry them as path segments): the state's
# projections in and out, the condition's embeddings and AdaLN modulation (module docstring)
FLOAT32_MODULES = frozenset({"in_proj", "out_proj", "time_emb", "seed_emb", "past_emb", "hist_proj", "z_proj", "dec_z",
                             "dec_hist", "dec_out", "out", "final", "modulation"})


def check_runtime(runtime: str) -> str:
    if runtime not in RUNTIMES:
        raise ValueError(f"runtime must be one of {', '.join(RUNTIMES)}, got {runtime!r}")
    return runtime


def _ort():
    try:
        import onnxruntime
    except ImportError:
        raise RuntimeError("the onnx runtimes need onnx and onnxruntime: pip install -e '.[onnx]' "
                           "(setup.sh installs them)") from None
    return onnxruntime


class OnnxModule:
    """An exported graph of ``module`` run on ONNX Runtime: ``self(*inputs)`` -> its first output as a
    tensor on the first input's device; any other attribute is ``module``'s."""

    def __init__(self, module: nn.Module, session: Any, names: Sequence[str], path: Path):
        self.__dict__.update(module=module, session=session, names=tuple(names), path=path)

    def __call__(self, *inputs: torch.Tensor) -> torch.Tensor:
        feeds = {n: x.detach().cpu().numpy() for n, x in zip(self.names, inputs)}
        out = self.session.run(None, feeds)[0]
        return torch.from_numpy(out).to(inputs[0].device)

    def __getattr__(self, name: str):
        return getattr(self.__dict__["module"], name)


class _Decode(nn.Module):
    """DART's decoder as a module of its own: (z, history) -> future states."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, z: torch.Tensor, history: torch.Tensor) -> torch.Tensor:
        return self.model.decode(z, history)


class OnnxDART:
    """:class:`~primal.models.baselines.dart.DARTModel` with its latent denoiser and its decoder on
    ONNX Runtime (``denoiser`` and ``decode``); everything else is the model's."""

    def __init__(self, model: nn.Module, denoiser: OnnxModule, decoder: OnnxModule):
        self.__dict__.update(model=model, denoiser=denoiser, decoder=decoder)

    def decode(self, z: torch.Tensor, history: torch.Tensor) -> torch.Tensor:
        return self.decoder(z, self.model._history(history))

    def __getattr__(self, name: str):
        return getattr(self.__dict__["model"], name)


class _Controlled(nn.Module):
    """An adaptor's controlled forward, given the control embedding e (B, d), as a module to export."""

    def __init__(self, adaptor: nn.Module):
        super().__init__()
        self.adaptor = adaptor

    def forward(self, x_t, t, condition, e, w):
        return self.adaptor.controlled(x_t, t, condition, e, w)


class OnnxAdaptor:
    """An adaptor whose two forwards run as graphs: without control (y = None, or w = 0 for every
    row: its base) and controlled (``y`` per row at strength ``w``), called exactly like
    :class:`primal.models.adapt.base.Adaptor`; any other attribute is the adaptor's. The control
    embedding e_y (one small layer, with the label checks) stays the module's."""

    def __init__(self, adaptor: nn.Module, base: OnnxModule, controlled: OnnxModule):
        self.__dict__.update(adaptor=adaptor, base_graph=base, controlled_graph=controlled)

    def __call__(self, x_t: torch.Tensor, t: torch.Tensor, seed: torch.Tensor, y=None, w=1.0) -> torch.Tensor:
        b = x_t.shape[0]
        w = torch.as_tensor(w, dtype=x_t.dtype, device=x_t.device).expand(b)
        t = t.expand(b) if t.dim() == 0 else t
        if y is None or not bool(w.any()):
            return self.base_graph(x_t, t, seed)
        with torch.no_grad():
            e = self.adaptor.control(y)
        return self.controlled_graph(x_t, t, seed, e, w.contiguous())

    def __getattr__(self, name: str):
        return getattr(self.__dict__["adaptor"], name)


def weights_sha256(module: nn.Module) -> str:
    """sha256 of a module's state (names, dtypes, shapes and values, in order)."""
    h = hashlib.sha256()
    for name, value in module.state_dict().items():
        v = value.detach().cpu().contiguous()
        h.update(f"{name}|{v.dtype}|{tuple(v.shape)}|".encode())
        h.update(v.reshape(-1).view(torch.uint8).numpy().tobytes() if v.numel() else b"")
    return h.hexdigest()


def graph_key(module: nn.Module, part: str, runtime: str) -> str:
    """The cache key of one exported graph (module docstring)."""
    ort = _ort()
    text = "|".join([weights_sha256(module), part, runtime, f"opset={OPSET}", f"format={GRAPH_FORMAT}",
                     f"torch={torch.__version__}",
                     f"onnxruntime={ort.__version__}"])
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _session(path: Path, threads: int):
    ort = _ort()
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = max(1, threads)
    opts.inter_op_num_threads = 1
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def _usable(path: Path, key: str, names: Sequence[str], threads: int):
    """The session of a cached graph, or (None, why it cannot be used)."""
    if not path.is_file():
        return None, "not built yet"
    try:
        session = _session(path, threads)
    except Exception as e:  # onnxruntime raises its own exception types for unreadable graphs
        return None, f"unreadable ({' '.join(str(e).split())[:160]})"
    found = session.get_modelmeta().custom_metadata_map.get(KEY_PROP)
    if found != key:
        return None, f"built for another checkpoint or settings (key {found}, expected {key})"
    inputs = [i.name for i in session.get_inputs()]
    if inputs != list(names):
        return None, f"inputs {inputs}, expected {list(names)}"
    return session, ""


def _export(module: nn.Module, example: Sequence[torch.Tensor], names: Sequence[str], out: Path) -> None:
    """Trace the module: the encoder stacks on their fast path (fast_encoder.py: constant shapes but
    the batch), never PyTorch's fused encoder kernel (no ONNX form). The tracer's warnings are
    silenced: they flag the modules' shape checks, constants of the graph by design (only the batch
    varies)."""
    axes = {n: {0: "batch"} for n in (*names, "out")}
    mha = torch.backends.mha.get_fastpath_enabled()
    for m in module.modules():
        if isinstance(getattr(m, "fast", None), FastEncoder):
            m.fast.clear()
    try:
        torch.backends.mha.set_fastpath_enabled(False)
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            torch.onnx.export(module, tuple(example), str(out), input_names=list(names), output_names=["out"],
                              dynamic_axes=axes, opset_version=OPSET, dynamo=False, do_constant_folding=True)
    finally:
        torch.backends.mha.set_fastpath_enabled(mha)


def _stamp(path: Path, key: str) -> None:
    """Write ``key`` into the graph's metadata (protobuf in, protobuf out)."""
    import onnx

    graph = onnx.load(str(path))
    props = {p.key: p.value for p in graph.metadata_props}
    props[KEY_PROP] = key
    onnx.helper.set_model_props(graph, props)
    onnx.save(graph, str(path))


def int8_nodes(path: Path) -> list[str]:
    """The nodes of a float32 graph that ``onnx-int8`` quantizes: MatMul / Gemm with a weight
    matrix outside :data:`FLOAT32_MODULES`; each Gemm also under the name of the MatMul the quantizer
    rewrites it to."""
    import onnx

    graph = onnx.load(str(path)).graph
    weights = {i.name for i in graph.initializer}
    names = [n.name for n in graph.node if n.op_type in ("MatMul", "Gemm") and n.input[1] in weights
             and not FLOAT32_MODULES & set(n.name.split("/"))]
    return names + [f"{n}_MatMul" for n in names]


def build_graph(module: nn.Module, example: Sequence[torch.Tensor], names: Sequence[str], path: Path,
                key: str, runtime: str) -> None:
    """Export ``module`` (and quantize its weights for ``onnx-int8``) to ``path``, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fp32 = tmp.with_name(tmp.name + ".fp32.onnx")
        try:
            _export(module, example, names, fp32)
            if runtime == "onnx-int8":
                from onnxruntime.quantization import QuantType, quantize_dynamic

                quantize_dynamic(str(fp32), str(tmp), weight_type=QuantType.QInt8, nodes_to_quantize=int8_nodes(fp32))
            else:
                fp32.replace(tmp)
            _stamp(tmp, key)
        finally:
            fp32.unlink(missing_ok=True)


def onnx_module(module: nn.Module, example: Sequence[torch.Tensor], names: Sequence[str], cache_dir: Path,
                part: str, runtime: str, threads: int | None = None) -> OnnxModule:
    """``module`` as an :class:`OnnxModule` from the cache in ``cache_dir`` (built when absent or
    unusable); ``example``: inputs of the right shapes and dtypes (any batch)."""
    threads = threads or torch.get_num_threads()
    key = graph_key(module, part, runtime)
    path = cache_dir / f"{part}.{runtime}.{key}.onnx"
    session, why = _usable(path, key, names, threads)
    if session is None:
        if why != "not built yet":
            print(f"{path}: rebuilding the graph: {why}", file=sys.stderr)
        build_graph(module, example, names, path, key, runtime)
        for old in cache_dir.glob(f"{part}.{runtime}.*.onnx"):  # graphs of earlier weights or versions
            if old != path:
                old.unlink(missing_ok=True)
        session, why = _usable(path, key, names, threads)
        if session is None:
            raise RuntimeError(f"{path}: the graph just built cannot be used: {why}")
    return OnnxModule(module, session, names, path)


def cache_dir_of(checkpoint: str | Path) -> Path:
    """Where the graphs of a checkpoint's weights are cached: ``<its dir>/.onnx/<its stem>``."""
    checkpoint = Path(checkpoint)
    return checkpoint.parent / ".onnx" / checkpoint.stem


def on_runtime(network: nn.Module, runtime: str, cache_dir: str | Path, threads: int | None = None):
    """The trained ``network`` (eval mode, CPU) to run on ``runtime``: itself for ``torch``, else its
    graph(s) on ONNX Runtime (one per part: DART's latent denoiser and decoder; an adaptor's base and
    controlled forward), cached in ``cache_dir`` (:func:`cache_dir_of` a checkpoint)."""
    from primal.models.adapt.base import Adaptor

    check_runtime(runtime)
    if runtime == "torch":
        return network
    cache_dir = Path(cache_dir)
    network = network.eval()
    d = network.dim_state
    if isinstance(network, Adaptor):  # its base (no control) and its controlled forward, two graphs
        x, t, cond = torch.zeros(2, network.horizon, d), torch.zeros(2, dtype=torch.long), torch.zeros(2, d)
        names = ("x_t", "t", "condition")
        base = onnx_module(network.base, (x, t, cond), names, cache_dir, "base", runtime, threads)
        controlled = onnx_module(_Controlled(network).eval(), (x, t, cond, torch.zeros(2, network.d_model),
                                                              torch.ones(2)), (*names, "e", "w"),
                                 cache_dir, "controlled", runtime, threads)
        return OnnxAdaptor(network, base, controlled)
    if hasattr(network, "decode") and hasattr(network, "denoiser"):  # DART: latent chain, then decoding
        hist = torch.zeros(2, network.history, d)
        z = torch.zeros(2, *network.latent_shape)
        t = torch.zeros(2, dtype=torch.long)
        den = onnx_module(network.denoiser, (z, t, hist), ("z_t", "t", "history"), cache_dir, "denoiser",
                          runtime, threads)
        dec = onnx_module(_Decode(network).eval(), (z, hist), ("z", "history"), cache_dir, "decoder", runtime,
                          threads)
        return OnnxDART(network, den, dec)
    history = getattr(network, "history", None)
    cond = torch.zeros(2, history, d) if history and history > 1 else torch.zeros(2, d)
    x = torch.zeros(2, network.horizon, d)
    t = torch.zeros(2, dtype=torch.long)
    return onnx_module(network, (x, t, cond), ("x_t", "t", "condition"), cache_dir, "denoiser", runtime, threads)


def max_relative_error(a: torch.Tensor | np.ndarray, b: torch.Tensor | np.ndarray) -> float:
    """max |a - b| / max |b|: how the equivalence tests and benchmarks compare two runtimes."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-12))
