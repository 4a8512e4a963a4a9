"""The ONNX Runtime path (primal.models.onnx_runtime): every denoiser kind equals its PyTorch module
(fp32, batch 1 and 64, several t), int8 stays close, a rollout on the runtime follows the torch one,
and the graph cache is keyed, rebuilt when stale or corrupt, and never silently reused."""
from __future__ import annotations

import pytest
import torch

pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

from demo_fakes import standing_init  # noqa: E402
from primal.body.models import MannequinBody  # noqa: E402
from primal.diffusion.sampler import DDPMSampler  # noqa: E402
from primal.diffusion.schedule import NoiseSchedule  # noqa: E402
from primal.models.onnx_runtime import max_relative_error, on_runtime  # noqa: E402
from primal.models.registry import build_network  # noqa: E402
from primal.rollout.generator import Rollout, RolloutConfig  # noqa: E402

SMALL = {"d_model": 32, "depth": 2, "heads": 2, "ff": 64, "dropout": 0.0}
KINDS = {"incontext": {"horizon": 15, "num_timesteps": 50}, "adaln": {"horizon": 15, "num_timesteps": 50},
         "dip": {"history": 3, "future": 6, "num_timesteps": 10},
         "dart": {"history": 2, "future": 8, "latent_dim": 16, "num_timesteps": 10}}
D = 267


def network(kind: str, seed: int = 0):
    torch.manual_seed(seed)
    net = build_network({"kind": kind, **SMALL, **KINDS[kind]}, normalize=kind in ("incontext", "adaln")).eval()
    if hasattr(net, "normalizer"):  # non-trivial statistics, as a trained model has
        net.normalizer.mean.normal_(0, 0.1)
        net.normalizer.std.uniform_(0.5, 2.0)
    return net


def inputs(net, b: int, t: int, g: torch.Generator):
    """(x_t, t, condition) of a batch for ``net`` (DART: its latent denoiser's)."""
    tt = torch.full((b,), t, dtype=torch.long)
    if hasattr(net, "decode"):
        return torch.randn(b, *net.latent_shape, generator=g), tt, torch.randn(b, net.history, D, generator=g)
    cond = torch.randn(b, net.history, D, generator=g) if getattr(net, "history", 1) > 1 else torch.randn(b, D, generator=g)
    return torch.randn(b, net.horizon, D, generator=g), tt, cond


@pytest.mark.parametrize("kind", list(KINDS))
def test_fp32_graph_equals_the_module(kind, tmp_path):
    net = network(kind)
    run = on_runtime(net, "onnx", tmp_path)
    g = torch.Generator().manual_seed(1)
    for b in (1, 64):
        for t in (0, 5, net.num_timesteps - 1):
            x, tt, c = inputs(net, b, t, g)
            with torch.no_grad():
                if kind == "dart":
                    ref, got = net.denoiser(x, tt, c), run.denoiser(x, tt, c)
                    assert max_relative_error(run.decode(x, c), net.decode(x, c)) < 1e-4
                else:
                    ref, got = net(x, tt, c), run(x, tt, c)
            assert got.shape == ref.shape and max_relative_error(got, ref) < 1e-4, (kind, b, t)
    assert run.horizon == net.horizon and run.num_timesteps == net.num_timesteps  # the module's attributes


def test_fp32_graph_of_an_incontext_with_a_history_equals_the_module(tmp_path):
    torch.manual_seed(0)
    net = build_network({"kind": "incontext", **SMALL, **KINDS["incontext"], "history": 15, "history_stride": 7}).eval()
    run = on_runtime(net, "onnx", tmp_path)
    g = torch.Generator().manual_seed(1)
    for b in (1, 64):
        x, tt, c = inputs(net, b, 5, g)
        assert c.shape == (b, 15, D)
        with torch.no_grad():
            assert max_relative_error(run(x, tt, c), net(x, tt, c)) < 1e-4, b


def test_int8_graph_stays_close(tmp_path):
    net = network("incontext")
    run = on_runtime(net, "onnx-int8", tmp_path)
    x, tt, c = inputs(net, 8, 10, torch.Generator().manual_seed(2))
    with torch.no_grad():
        got, ref = run(x, tt, c), net(x, tt, c)
    # quantized weights: not equal, but the same function (on this tiny random network the mean error is
    # about 10 % of the mean output; what int8 does to the metrics of a trained model is a report's job)
    assert 0 < max_relative_error(got, ref) < 0.5
    assert float((got - ref).abs().mean() / ref.abs().mean()) < 0.2
    assert float(torch.corrcoef(torch.stack([got.flatten(), ref.flatten()]))[0, 1]) > 0.98
    assert "onnx-int8" in run.path.name


@pytest.mark.parametrize("kind", ["incontext", "adaln"])
def test_int8_quantizes_the_transformer_body_only(kind, tmp_path):
    """The blocks' weight matrices become int8; the state's projections, the condition's embeddings
    and AdaLN's modulation stay float32 (docs/models.md#runtimes)."""
    import onnx

    run = on_runtime(network(kind), "onnx-int8", tmp_path)
    nodes = onnx.load(str(run.path)).graph.node
    quantized = [n.name for n in nodes if n.op_type in ("MatMulInteger", "DynamicQuantizeMatMul")]
    float_mm = [n.name for n in nodes if n.op_type in ("MatMul", "Gemm")]
    assert len(quantized) == 4 * SMALL["depth"]  # per block: qkv, attention out, the two feed-forward layers
    kept_float = {"incontext": ("in_proj", "out_proj", "time_emb", "seed_emb"),
                  "adaln": ("in_proj", "final", "time_emb", "seed_emb", "modulation")}[kind]
    for kept in kept_float:
        assert any(kept in n for n in float_mm), kept
        assert not any(kept in n.split("/") for n in quantized), kept


def test_a_rollout_on_the_runtime_follows_the_torch_one(tmp_path):
    """240 frames from the same initial state and seed: joints within 1 mm of the torch rollout."""
    body = MannequinBody()
    net = network("incontext")
    sampler = DDPMSampler(NoiseSchedule(50))
    transl, rot, betas = standing_init(body)
    joints = {}
    for runtime in ("torch", "onnx"):
        rollout = Rollout(on_runtime(net, runtime, tmp_path), sampler, body, RolloutConfig(num_steps=10))
        out = rollout.generate(transl, rot, betas, 240, generator=torch.Generator().manual_seed(0))
        joints[runtime] = out.joints
    assert joints["torch"].shape[1] == 240
    assert float((joints["onnx"] - joints["torch"]).norm(dim=-1).max()) < 1e-3


def test_the_cache_is_keyed_reused_and_rebuilt_when_stale_or_corrupt(tmp_path, capsys):
    net = network("incontext")
    first = on_runtime(net, "onnx", tmp_path).path
    stamp = first.stat().st_mtime_ns
    assert on_runtime(net, "onnx", tmp_path).path == first and first.stat().st_mtime_ns == stamp  # reused
    other = on_runtime(network("incontext", seed=1), "onnx", tmp_path).path
    assert other != first and not first.exists()  # other weights: another key; the stale graph goes
    first = other
    first.write_bytes(first.read_bytes()[:1000])  # truncated
    again = on_runtime(network("incontext", seed=1), "onnx", tmp_path)
    err = capsys.readouterr().err
    assert str(first) in err and "rebuilding the graph: unreadable" in err and err.count("\n") == 1
    x, tt, c = inputs(again, 2, 3, torch.Generator().manual_seed(3))
    with torch.no_grad():
        assert max_relative_error(again(x, tt, c), network("incontext", seed=1)(x, tt, c)) < 1e-4
    # a graph of other weights (or other input names) put in its place is not used
    foreign = on_runtime(network("adaln", seed=2), "onnx", tmp_path / "foreign").path
    first.write_bytes(foreign.read_bytes())
    on_runtime(network("incontext", seed=1), "onnx", tmp_path)
    assert "built for another checkpoint or settings" in capsys.readouterr().err


def test_an_unknown_runtime_is_refused(tmp_path):
    from primal.rollout.factory import load_generator

    with pytest.raises(ValueError, match="runtime must be one of torch, onnx, onnx-int8"):
        on_runtime(network("incontext"), "tensorrt", tmp_path)
    with pytest.raises(ValueError, match="runtime must be one of"):
        load_generator(str(tmp_path / "x.ckpt"), runtime="onnx8")


def test_eval_runtime_runs_every_model_of_the_protocols_and_diagnostics_on_it(tmp_path):
    """``eval.runtime`` reaches every model the protocols, studies and diagnostics load."""
    from fakes import diagnostics_config, diagnostics_workspace
    from primal.diagnostics.context import make_context
    from primal.models.onnx_runtime import OnnxModule

    ws = diagnostics_workspace(tmp_path, models=("incontext_15f",))
    ctx = make_context(diagnostics_config("eval.runtime=onnx-int8"), ws, models=["incontext_15f"], num_steps=2)
    gen = ctx.models[0].generator
    assert ctx.runtime == gen.runtime == "onnx-int8" and isinstance(gen.model, OnnxModule)
    assert gen.model.path.parent.parent == ws / "models" / "incontext_15f" / ".onnx"  # cached beside the checkpoint
    assert ctx.setting == "smoke; runtime: onnx-int8"
    assert make_context(diagnostics_config(), ws, models=["incontext_15f"], num_steps=2).models[0].generator.runtime == "torch"


def adaptor(method: str, control: str, base_kind: str = "incontext"):
    """An adaptor over a small base whose control branch changes the output (no zero init left)."""
    from primal.models.adapt.factory import build_adaptor

    net = build_adaptor(network(base_kind), method, control, num_actions=5).eval()
    torch.manual_seed(3)
    for name, p in net.named_parameters():
        if name.startswith(("zero.", "control.")):
            p.data.normal_(0, 0.3)
    return net


@pytest.mark.parametrize("method,control,base_kind", [
    ("controlnet", "action", "incontext"), ("controlnet", "target", "incontext"), ("omnicontrolnet", "action", "incontext"),
    ("finetune", "target", "incontext"), ("controlnet", "target", "adaln")])
def test_an_adaptor_on_the_runtime_equals_the_module(method, control, base_kind, tmp_path):
    """The base with its adaptor and control inputs: without control, controlled per row (w 0 or 1), and
    under classifier-free guidance, at batch 1 and 64."""
    from primal.models.adapt.guided import GuidedAdaptor

    net = adaptor(method, control, base_kind)
    run = on_runtime(net, "onnx", tmp_path)
    g = torch.Generator().manual_seed(4)
    for b in (1, 64):
        x, tt, c = inputs(net.base, b, 7, g)
        y = torch.randint(0, 5, (b,), generator=g) if control == "action" else 3 * torch.randn(b, 2, generator=g)
        w = (torch.arange(b) % 2).float() if b > 1 else torch.ones(1)
        with torch.no_grad():
            controlled, plain = net(x, tt, c, y, w), net(x, tt, c)
            assert max_relative_error(run(x, tt, c, y, w), controlled) < 1e-4, (method, control, b)
            assert max_relative_error(run(x, tt, c), plain) < 1e-4 and max_relative_error(controlled, plain) > 1e-3
            guided, guided_run = GuidedAdaptor(net, y, 2.0), GuidedAdaptor(run, y, 2.0)
            assert max_relative_error(guided_run(x, tt, c), guided(x, tt, c)) < 1e-4
    assert {p.name.split(".")[0] for p in tmp_path.glob("*.onnx")} == {"base", "controlled"}
    if control == "action":
        with pytest.raises(ValueError, match=r"action labels must be in \[0, 5\)"):
            run(x, tt, c, torch.full((b,), 9), w)


def test_the_adaptation_protocols_run_on_the_runtime(tmp_path):
    """eval.runtime reaches the base and every adaptor of the adaptation protocols."""
    from adapt_fakes import write_base_checkpoint
    from primal.eval.protocols import load_adapted_models
    from primal.models.adapt.checkpoint import load_base, save_adaptor
    from primal.models.adapt.factory import build_adaptor
    from primal.models.onnx_runtime import OnnxAdaptor

    base = write_base_checkpoint(tmp_path / "base.ckpt")
    path = tmp_path / "adapt" / "controlnet_target" / "adaptor.pt"
    path.parent.mkdir(parents=True)
    save_adaptor(path, build_adaptor(load_base(base)[0], "controlnet", "target"), base)
    models, _, _ = load_adapted_models(["controlnet"], "target", tmp_path / "adapt", base, num_steps=2,
                                       runtime="onnx")
    assert [m.generator.runtime for m in models] == ["onnx", "onnx"]  # the adaptor's row and the base row
    bound = models[0].control(torch.zeros(1, 2))  # the per-sequence conditioner of the adaptor
    assert isinstance(bound.adaptor, OnnxAdaptor)
    assert bound.adaptor.base_graph.path.parent == path.parent / ".onnx" / "adaptor"  # cached beside the adaptor


def test_the_demo_runs_on_the_runtime_it_is_given_and_records_it(tmp_path):
    from fakes import diagnostics_workspace
    from primal.demo.cli import build, compose

    ws = diagnostics_workspace(tmp_path, models=("incontext_15f",))
    cfg = compose([f"checkpoint={ws}/models/incontext_15f/model.ckpt", "runtime=onnx", f"init.split={ws}/store/test",
                   "num_steps=2", "port=18730"])
    session = build(cfg)
    try:
        assert session.producer.rollout.runtime == "onnx" and session.meta["runtime"] == "onnx"
    finally:
        session.server.stop()
