"""Adaptors (docs/adaptation.md): identity at initialisation, which parameters train, CFG."""
from __future__ import annotations

import pytest
import torch

from primal.models.adapt import ADAPTORS, GuidedAdaptor, build_adaptor
from primal.models.factory import build_denoiser

KINDS = ["incontext", "adaln"]
METHODS = sorted(ADAPTORS)
D = 267


def random_base(kind: str, seed: int = 0):
    """A tiny base with every weight random (AdaLN's zero modulation too, so no block is trivial)."""
    torch.manual_seed(seed)
    base = build_denoiser(kind=kind, d_model=32, depth=3, heads=4, ff=64)
    with torch.no_grad():
        for p in base.parameters():
            p.normal_(0, 0.2)
    return base.eval()


def inputs(b: int, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(b, 15, D, generator=g), torch.randint(0, 50, (b,), generator=g),
            torch.randn(b, D, generator=g))


def control(kind: str, b: int):
    return torch.arange(b) % 5 if kind == "action" else torch.randn(b, 2, generator=torch.Generator().manual_seed(2))


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("ctrl", ["action", "target"])
def test_identity_at_initialisation(kind, method, ctrl):
    base = random_base(kind)
    adaptor = build_adaptor(base, method, ctrl).eval()
    for b in (3, 70):  # 70 > the fast path's CPU chunk of 64 sequences
        x, t, s = inputs(b)
        y = control(ctrl, b)
        with torch.no_grad():  # InContext: the inference fast path
            ref, out = base(x, t, s), adaptor(x, t, s, y)
        assert torch.equal(out, ref)
        base.fast_inference = False  # InContext's module path without autograd
        with torch.no_grad():
            ref, out = base(x, t, s), adaptor(x, t, s, y)
        base.fast_inference = True
        assert torch.equal(out, ref)
        # autograd on (training): inputs that require grad keep PyTorch's attention on its autograd
        # path in both models (with none, MultiheadAttention takes a native kernel in the frozen base)
        x = x.requires_grad_()
        ref, out = base(x, t, s), adaptor(x, t, s, y)
        assert torch.equal(out, ref)


def intended(method: str, names: list[str]) -> set[str]:
    if method == "finetune":
        return set(names)
    return {n for n in names if n.startswith(("ctrl.", "zero.", "control."))}


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("method", METHODS)
def test_only_intended_parameters_receive_gradients(kind, method):
    adaptor = build_adaptor(random_base(kind), method, "action")
    with torch.no_grad():  # move off the initial point, where the zero Linears block every gradient
        for name, p in adaptor.named_parameters():
            if name.startswith(("zero.", "control.")):
                p.normal_(0, 0.2)
    adaptor.train()
    x, t, s = inputs(4)
    adaptor(x, t, s, control("action", 4)).square().mean().backward()
    names = [n for n, _ in adaptor.named_parameters()]
    with_grad = {n for n, p in adaptor.named_parameters() if p.grad is not None and bool(p.grad.abs().sum() > 0)}
    want = intended(method, names)
    assert with_grad == want
    assert {n for n, p in adaptor.named_parameters() if p.requires_grad} == want
    assert set(adaptor.trainable_state()) == want


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("method", ["controlnet", "omnicontrolnet"])
def test_cfg_w0_is_the_frozen_base(kind, method):
    base = random_base(kind)
    adaptor = build_adaptor(base, method, "action")
    with torch.no_grad():  # a trained-looking adaptor: its branch changes the output
        for name, p in adaptor.named_parameters():
            if name.startswith(("zero.", "control.")):
                p.normal_(0, 0.2)
    adaptor.eval()
    x, t, s = inputs(4)
    y = torch.tensor([0, 1, 2, 3])
    with torch.no_grad():
        ref = base(x, t, s)
        assert torch.equal(adaptor(x, t, s, y, w=0.0), ref)
        assert torch.equal(GuidedAdaptor(adaptor, y, gamma=0.0)(x, t, s), ref)
        cond = adaptor(x, t, s, y, w=1.0)
        assert not torch.allclose(cond, ref)
        # the batched 2B forward: its w = 0 half is the base model on that batch, exactly
        xx, tt, ss = torch.cat([x, x]), torch.cat([t, t]), torch.cat([s, s])
        both = adaptor(xx, tt, ss, torch.cat([y, y]), torch.cat([torch.zeros(4), torch.ones(4)]))
        assert torch.equal(both[:4], base(xx, tt, ss)[:4])
        torch.testing.assert_close(both[:4], ref, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(both[4:], cond, atol=1e-5, rtol=1e-5)
        guided = GuidedAdaptor(adaptor, y, gamma=2.5)(x, t, s)
        torch.testing.assert_close(guided, both[:4] + 2.5 * (both[4:] - both[:4]))
        torch.testing.assert_close(GuidedAdaptor(adaptor, y, gamma=1.0)(x, t, s), cond)
