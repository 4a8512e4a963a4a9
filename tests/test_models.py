"""InContext and AdaLN denoisers: sizes, shapes, initialisation, gradients, determinism."""
import math

import pytest
import torch
from torch import nn

from primal.models.adaln import AdaLNBlock, AdaLNDenoiser
from primal.models.embeddings import SinusoidalPositionalEncoding, TimestepEmbedding, sinusoidal_table
from primal.models.factory import PAPER_PARAMS, DenoiserConfig, build_denoiser, num_parameters
from primal.models.incontext import InContextDenoiser
from primal.motion.layout import LAYOUT

KINDS = ["incontext", "adaln"]


@pytest.fixture(scope="module")
def paper_models():
    torch.manual_seed(0)
    return {k: build_denoiser(kind=k) for k in KINDS}


def inputs(B=2, N=15, D=267, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(B, N, D, generator=g), torch.randint(0, 50, (B,), generator=g), torch.randn(B, D, generator=g)


def small(kind, **kw):
    return build_denoiser(kind=kind, d_model=32, depth=2, heads=4, ff=64, **kw)


def test_paper_param_counts(paper_models):
    counts = {k: num_parameters(m) for k, m in paper_models.items()}
    assert counts == {"incontext": 13_488_139, "adaln": 17_557_003}
    for k, n in counts.items():
        assert abs(n - PAPER_PARAMS[k]) / PAPER_PARAMS[k] < 0.01


def test_incontext_uses_pre_ln_torch_encoder_layers(paper_models):
    m = paper_models["incontext"]
    assert isinstance(m.blocks, nn.ModuleList) and len(m.blocks) == 10
    for blk in m.blocks:
        assert isinstance(blk, nn.TransformerEncoderLayer) and blk.norm_first
        assert blk.linear1.out_features == 2048 and blk.self_attn.num_heads == 8
        assert num_parameters(blk) == 1_315_072
    assert num_parameters(m.time_emb) == 131_584  # Linear(256, 256)-SiLU-Linear(256, 256)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("horizon", [15, 8])
def test_forward_shapes(kind, horizon):
    m = build_denoiser(kind=kind, horizon=horizon).eval()
    assert m.horizon == horizon and m.dim_state == LAYOUT.dim == 267
    x, t, s = inputs(3, horizon)
    with torch.no_grad():
        assert m(x, t, s).shape == (3, horizon, 267)


def test_config_paths():
    cfg = DenoiserConfig(kind="adaln", d_model=32, depth=1, heads=4, ff=64, horizon=8)
    assert isinstance(build_denoiser(cfg), AdaLNDenoiser)
    m = build_denoiser({"kind": "incontext", "d_model": 32, "depth": 1, "heads": 4, "ff": 64})
    assert isinstance(m, InContextDenoiser) and m.horizon == 15
    with pytest.raises(ValueError):
        build_denoiser({"kind": "incontext", "width": 3})
    with pytest.raises(ValueError):
        build_denoiser(kind="unet")


def test_sinusoidal_tables():
    tab = sinusoidal_table(50, 8)
    for p, k in [(0, 0), (3, 1), (49, 3)]:
        w = 10000 ** (-2 * k / 8)
        assert tab[p, 2 * k].item() == pytest.approx(math.sin(p * w), abs=1e-6)
        assert tab[p, 2 * k + 1].item() == pytest.approx(math.cos(p * w), abs=1e-6)
    pe = SinusoidalPositionalEncoding(8, max_len=16)
    torch.testing.assert_close(pe(torch.zeros(2, 16, 8)), tab[:16].expand(2, 16, 8))
    with pytest.raises(ValueError):
        pe(torch.zeros(1, 17, 8))
    te = TimestepEmbedding(50, 8)
    assert "table" not in te.state_dict()  # fixed, not learned, not saved


def test_incontext_block_by_block_equals_forward():
    m = small("incontext").eval()
    x, t, s = inputs()
    with torch.no_grad():
        h = m.embed(x, t, s)
        assert h.shape == (2, 16, 32)
        for blk in m.blocks:
            h = blk(h)
        torch.testing.assert_close(m.head(h), m(x, t, s))


def test_adaln_zero_init_block_is_identity():
    blk = AdaLNBlock(256, 8, 2048, 0.1)
    assert torch.count_nonzero(blk.modulation[-1].weight) == 0
    h, c = torch.randn(2, 15, 256), torch.randn(2, 256)
    for mode in (blk.train, blk.eval):
        mode()
        assert torch.equal(blk(h, c), h)
    m = small("adaln").eval()
    x, t, s = inputs()
    with torch.no_grad():
        h0, c0 = m.embed(x, t, s)
        h1, _ = m.forward_features(x, t, s)
        torch.testing.assert_close(h1, h0)  # the whole stack is the identity at init
        torch.testing.assert_close(m.head(h1, c0), m(x, t, s))


@pytest.mark.parametrize("kind", KINDS)
def test_gradients_flow(kind):
    torch.manual_seed(0)
    m = small(kind, dropout=0.0).train()
    if kind == "adaln":  # leave adaLN-Zero: gates of 0 block the gradient of attention and MLP
        for blk in m.blocks:
            nn.init.normal_(blk.modulation[-1].weight, std=0.02)
    x, t, s = inputs(D=267)
    x.requires_grad_(True)
    s.requires_grad_(True)
    m(x, t, s).square().mean().backward()
    for name, p in m.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name
    assert x.grad.abs().sum() > 0 and s.grad.abs().sum() > 0


def test_adaln_grads_at_init_reach_modulation():
    m = small("adaln").train()
    x, t, s = inputs()
    m(x, t, s).square().mean().backward()
    for blk in m.blocks:
        assert blk.modulation[-1].weight.grad.abs().sum() > 0


@pytest.mark.parametrize("kind", KINDS)
def test_eval_is_deterministic_and_conditioned(kind):
    torch.manual_seed(0)
    m = small(kind)
    if kind == "adaln":
        for blk in m.blocks:
            nn.init.normal_(blk.modulation[-1].weight, std=0.02)
    x, t, s = inputs()
    m.eval()
    with torch.no_grad():
        y = m(x, t, s)
        assert torch.equal(y, m(x, t, s))
        assert not torch.allclose(y, m(x, (t + 1) % 50, s))  # depends on t
        assert not torch.allclose(y, m(x, t, s + 1))  # depends on the seed
    m.train()
    with torch.no_grad():
        assert not torch.allclose(m(x, t, s), m(x, t, s))  # dropout is active in training


@pytest.mark.parametrize("B", [1, 9, 70])  # transposed weights (<= 128 tokens), F.linear, CPU chunks of 64
def test_incontext_fast_inference_path_equals_module_path(B):
    m = small("incontext").eval()
    x, t, s = inputs(B=B)
    with torch.no_grad():
        fast = m(x, t, s)
        m.fast_inference = False
        ref = m(x, t, s)
    torch.testing.assert_close(fast, ref, atol=1e-5, rtol=1e-5)
