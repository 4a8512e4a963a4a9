"""Cosine schedule, posterior coefficients, timestep spacings and the ancestral DDPM sampler."""
import math

import numpy as np
import pytest
import torch
from torch import nn

from primal.diffusion.sampler import SPACINGS, DDPMSampler, StepOutput, make_timesteps
from primal.diffusion.schedule import NoiseSchedule

T = 50


def np_alpha_bar(u):
    return np.cos((u + 0.008) / 1.008 * np.pi / 2) ** 2


def np_schedule():
    """Closed-form reference, written independently of the module (float64 numpy)."""
    i = np.arange(T)
    betas = np.minimum(1 - np_alpha_bar((i + 1) / T) / np_alpha_bar(i / T), 0.999)
    abar = np.cumprod(1 - betas)
    abar_prev = np.concatenate([[1.0], abar[:-1]])
    return betas, abar, abar_prev


@pytest.fixture(scope="module")
def sched():
    return NoiseSchedule(T)


# --- schedule -----------------------------------------------------------------------------------
def test_cosine_betas_and_cumprod(sched):
    betas, abar, _ = np_schedule()
    np.testing.assert_allclose(sched.betas.numpy(), betas, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(sched.alphas.numpy(), 1 - betas, rtol=1e-12)
    np.testing.assert_allclose(sched.alphas_cumprod.numpy(), abar, rtol=1e-10)
    # hand values: beta_0 = 1 - f(1/50)/f(0); the last beta is capped
    f = lambda u: math.cos((u + 0.008) / 1.008 * math.pi / 2) ** 2  # noqa: E731
    assert sched.betas[0].item() == pytest.approx(1 - f(1 / 50) / f(0), rel=1e-12)
    assert sched.betas[-1].item() == 0.999
    assert (sched.betas[:-1] < 0.999).all()
    assert torch.all(sched.betas[1:] > sched.betas[:-1])
    assert sched.alphas_cumprod[-1].item() < 1e-5  # x_T is nearly pure noise


def test_posterior_tables(sched):
    betas, abar, abar_prev = np_schedule()
    var = betas * (1 - abar_prev) / (1 - abar)
    c0 = betas * np.sqrt(abar_prev) / (1 - abar)
    ct = (1 - abar_prev) * np.sqrt(1 - betas) / (1 - abar)
    np.testing.assert_allclose(sched.posterior_variance.numpy(), var, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(sched.posterior_mean_coef1.numpy(), c0, rtol=1e-9)
    np.testing.assert_allclose(sched.posterior_mean_coef2.numpy(), ct, rtol=1e-9, atol=1e-15)
    assert sched.posterior_variance[0].item() == 0.0
    for t in (1, 10, 49):  # one-step posterior(t, t-1) is the table row
        c_x0, c_xt, v = sched.posterior(t, t - 1)
        assert (c_x0, c_xt, v) == pytest.approx((c0[t], ct[t], var[t]), rel=1e-9)


@pytest.mark.parametrize("t,s", [(49, 42), (42, 35), (6, 0), (49, 0), (20, 19), (4, -1)])
def test_strided_posterior_is_gaussian_conditioning(sched, t, s):
    """q(x_s | x_t, x0) by conditioning the joint Gaussian of (x_s, x_t) given x0."""
    _, abar, _ = np_schedule()
    a_t = abar[t]
    a_s = abar[s] if s >= 0 else 1.0
    a = a_t / a_s  # x_t = sqrt(a) x_s + sqrt(1 - a) e
    cov = math.sqrt(a) * (1 - a_s)  # Cov(x_s, x_t | x0)
    c_xt = cov / (1 - a_t)
    c_x0 = math.sqrt(a_s) - c_xt * math.sqrt(a_t)
    var = (1 - a_s) - cov ** 2 / (1 - a_t)
    got = sched.posterior(t, s)
    assert got[0] == pytest.approx(c_x0, rel=1e-9, abs=1e-12)
    assert got[1] == pytest.approx(c_xt, rel=1e-9, abs=1e-12)
    assert got[2] == pytest.approx(var, rel=1e-7, abs=1e-12)


def test_add_noise(sched):
    _, abar, _ = np_schedule()
    g = torch.Generator().manual_seed(0)
    x0, noise = torch.randn(4, 15, 267, generator=g), torch.randn(4, 15, 267, generator=g)
    t = torch.tensor([0, 7, 30, 49])
    xt = sched.add_noise(x0, noise, t)
    for b in range(4):
        a = abar[t[b]]
        ref = math.sqrt(a) * x0[b].double() + math.sqrt(1 - a) * noise[b].double()
        torch.testing.assert_close(xt[b].double(), ref, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(sched.add_noise(x0, noise, 7), sched.add_noise(x0, noise, torch.full((4,), 7)))
    assert xt.dtype == torch.float32


def test_posterior_rejects_bad_steps(sched):
    with pytest.raises(ValueError):
        sched.posterior(50, 49)
    with pytest.raises(ValueError):
        sched.posterior(10, 10)


# --- spacings -----------------------------------------------------------------------------------
@pytest.mark.parametrize("spacing", ["trailing", "linspace"])
@pytest.mark.parametrize("K", list(range(1, T + 1)))
def test_spacings_start_at_T_minus_1(spacing, K):
    ts = make_timesteps(T, K, spacing)
    assert ts.dtype == torch.long and len(ts) == K
    assert ts[0].item() == T - 1
    assert torch.all(ts[1:] < ts[:-1]) and ts[-1].item() >= 0
    if spacing == "linspace" and K > 1:
        assert ts[-1].item() == 0


@pytest.mark.parametrize("K", [1, 7, 10, 50])
def test_trailing_default_sampler(K, sched):
    sampler = DDPMSampler(sched)
    ts = sampler.set_timesteps(K)
    assert ts[0].item() == 49 and torch.all(ts[1:] < ts[:-1]) and ts[-1].item() >= 0
    chain = ts.tolist() + [-1]  # the chain always ends at the clean end
    assert [sampler.previous_timestep(i) for i in range(K)] == chain[1:]


def test_spacing_values():
    assert make_timesteps(T, 10, "trailing").tolist() == [49, 44, 39, 34, 29, 24, 19, 14, 9, 4]
    assert make_timesteps(T, 7, "trailing").tolist() == [49, 42, 35, 28, 20, 13, 6]
    assert make_timesteps(T, 50, "trailing").tolist() == list(range(49, -1, -1))
    assert make_timesteps(T, 50, "linspace").tolist() == list(range(49, -1, -1))


def test_leading_reproduces_release_bug_only_under_its_option():
    lead = lambda K: make_timesteps(T, K, "leading").tolist()  # noqa: E731
    assert lead(30)[0] == 29  # starts at K-1 for 25 < K < 50
    assert lead(7) == [42, 35, 28, 21, 14, 7, 0]
    assert lead(10)[0] == 45 and lead(1) == [0]
    assert lead(50) == list(range(49, -1, -1))  # only K = T is unaffected
    for K in range(1, T):
        assert lead(K)[0] < T - 1
    assert DDPMSampler(NoiseSchedule(T)).spacing == "trailing"
    assert set(SPACINGS) == {"trailing", "linspace", "leading"}
    with pytest.raises(ValueError):
        make_timesteps(T, 0, "trailing")
    with pytest.raises(ValueError):
        make_timesteps(T, 10, "uniform")


# --- step and sample ----------------------------------------------------------------------------
class FixedX0(nn.Module):
    """A 'denoiser' that always predicts the same x0 and records its inputs."""

    def __init__(self, x0, horizon=15, dim_state=267):
        super().__init__()
        self.x0, self.horizon, self.dim_state = x0, horizon, dim_state
        self.calls = []

    def forward(self, x_t, t, seed):
        assert t.dtype == torch.long and t.shape == (x_t.shape[0],) and seed.shape[0] == x_t.shape[0]
        self.calls.append((int(t[0]), x_t.clone()))
        return self.x0.expand_as(x_t).clone()


class TinyModel(nn.Module):
    horizon, dim_state = 4, 6

    def __init__(self):
        super().__init__()
        torch.manual_seed(0)
        self.lin = nn.Linear(6, 6)
        self.temb = nn.Embedding(T, 6)

    def forward(self, x_t, t, seed):
        return torch.tanh(self.lin(x_t) + self.temb(t)[:, None] + seed[:, None])


def test_step_guidance_shifts_mean_by_std_g(sched):
    sampler = DDPMSampler(sched)
    g0 = torch.Generator().manual_seed(1)
    x_t, x0_hat, g = (torch.randn(2, 15, 267, generator=g0) for _ in range(3))
    t, t_prev = 35, 28
    plain = sampler.step(x0_hat, t, t_prev, x_t, torch.Generator().manual_seed(5))
    guided = sampler.step(x0_hat, t, t_prev, x_t, torch.Generator().manual_seed(5), guidance_mean_shift=g)
    assert isinstance(guided, StepOutput)
    c_x0, c_xt, var = sched.posterior(t, t_prev)
    assert guided.std == plain.std == pytest.approx(math.sqrt(var))
    torch.testing.assert_close(plain.mean, c_x0 * x0_hat + c_xt * x_t)
    torch.testing.assert_close(guided.mean - plain.mean, guided.std * g, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(guided.prev_sample - plain.prev_sample, guided.std * g, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(guided.pred_original_sample, x0_hat)


def test_last_step_returns_x0_hat_without_noise(sched):
    sampler = DDPMSampler(sched)
    x_t, x0_hat = torch.randn(2, 15, 267), torch.randn(2, 15, 267)
    gen = torch.Generator().manual_seed(0)
    state = gen.get_state()
    out = sampler.step(x0_hat, 4, -1, x_t, gen, guidance_mean_shift=torch.ones_like(x0_hat))
    assert out.std == 0.0 and torch.equal(out.prev_sample, x0_hat)
    assert torch.equal(gen.get_state(), state)  # no noise drawn


def test_sample_is_deterministic_under_a_generator(sched):
    model = TinyModel().eval()
    sampler = DDPMSampler(sched)
    seed = torch.randn(3, 6)
    run = lambda s, K=10: sampler.sample(model, seed, K, generator=torch.Generator().manual_seed(s))  # noqa: E731
    a, b, c = run(0), run(0), run(1)
    assert a.shape == (3, 4, 6)
    assert torch.equal(a, b) and not torch.allclose(a, c)
    assert not torch.equal(run(0, 50), a)


def test_sample_calls_guidance_for_t_prev_ge_0(sched):
    model = TinyModel().eval()
    sampler = DDPMSampler(sched)
    seed = torch.randn(2, 6)
    seen = []

    def guidance(x0_hat, t):
        seen.append(t)
        return torch.ones_like(x0_hat)

    plain = sampler.sample(model, seed, 7, generator=torch.Generator().manual_seed(3))
    none = sampler.sample(model, seed, 7, generator=torch.Generator().manual_seed(3),
                          guidance=lambda x, t: None)
    guided = sampler.sample(model, seed, 7, generator=torch.Generator().manual_seed(3), guidance=guidance)
    assert seen == [49, 42, 35, 28, 20, 13]  # not at the last step (t=6 -> clean, sigma = 0)
    assert torch.equal(plain, none) and not torch.allclose(plain, guided)


@pytest.mark.parametrize("K", [T, 7])
def test_fixed_x0_model_reproduces_q_marginals_and_converges(sched, K):
    """With the true x0 the ancestral chain samples q(x_t | x0) = N(sqrt(abar_t) x0, 1 - abar_t)."""
    x0 = torch.tensor([[[0.5, -1.0, 2.0, 0.0]]], dtype=torch.float64)  # (1, 1, 4)
    model = FixedX0(x0, horizon=1, dim_state=4)
    B = 4000
    out = DDPMSampler(sched).sample(model, torch.zeros(B, 4, dtype=torch.float64), K,
                                    generator=torch.Generator().manual_seed(0))
    assert out.shape == (B, 1, 4) and torch.equal(out, x0.expand(B, 1, 4))
    ts = make_timesteps(T, K, "trailing").tolist()
    assert [t for t, _ in model.calls] == ts
    _, abar, _ = np_schedule()
    for t, x_t in model.calls:
        mean, var = x_t.mean(0)[0], x_t.var(0)[0]  # (4,)
        torch.testing.assert_close(mean, math.sqrt(abar[t]) * x0[0, 0], rtol=0, atol=0.1)
        torch.testing.assert_close(var, torch.full((4,), 1 - abar[t], dtype=torch.float64), rtol=0.15, atol=1e-3)
    # the input to the final denoising call is already close to x0
    t_last, x_last = model.calls[-1]
    sigma = math.sqrt(1 - abar[t_last])
    err = (x_last - x0).abs().mean().item()  # E|N(0, sigma^2)| = sigma sqrt(2 / pi)
    assert err == pytest.approx(sigma * math.sqrt(2 / math.pi), rel=0.05)
    if K == T:
        assert t_last == 0 and err < 0.05


class TwoPointPosterior(nn.Module):
    """The exact denoiser E[x0 | x_t] of x0 in {low (p = 1 - minor), high (p = minor)}; with
    ``sharpness`` < 1 a hedging one, that weighs the evidence in x_t too little."""

    def __init__(self, sched, low: float, high: float, minor: float, sharpness: float = 1.0):
        super().__init__()
        self.abar, self.points = sched.alphas_cumprod, torch.tensor([low, high], dtype=torch.float64)
        self.log_p = torch.tensor([1 - minor, minor], dtype=torch.float64).log()
        self.sharpness = sharpness
        self.horizon, self.dim_state = 1, 1

    def forward(self, x, t, seed):
        a = self.abar[t].to(x)[:, None, None, None]  # (B, 1, 1, 1)
        logits = -self.sharpness * (x[..., None] - a.sqrt() * self.points) ** 2 / (2 * (1 - a)) + self.log_p
        return (logits.softmax(-1) * self.points).sum(-1)


def test_the_chain_keeps_a_minor_mode_that_an_exact_denoiser_holds(sched):
    """A model that (almost) never leaves its main mode (the fidelity study's restarts) is not the
    sampler's doing: with the exact posterior mean of an 85 / 15 two-point distribution, the K = 50
    chain lands on the minor point about 15 % of the time and nowhere in between."""
    model = TwoPointPosterior(sched, -0.5, 2.5, 0.15)
    out = DDPMSampler(sched).sample(model, torch.zeros(20000, 1, dtype=torch.float64), T,
                                    generator=torch.Generator().manual_seed(0)).flatten()
    assert (out > 1.0).double().mean().item() == pytest.approx(0.15, abs=0.015)
    assert ((out - 1.0).abs() < 1.0).double().mean().item() < 0.01


def minor_share(sched, model, **sampler_kw) -> float:
    out = DDPMSampler(sched, **sampler_kw).sample(model, torch.zeros(20000, 1, dtype=torch.float64), T,
                                                  generator=torch.Generator().manual_seed(0)).flatten()
    return (out > 1.0).double().mean().item()


def test_temperature_brings_back_the_minor_mode_a_hedging_denoiser_drops(sched):
    """The fidelity study's temperature rows in miniature: a denoiser that weighs x_t too little
    (sharpness 0.3) lands on the 15 % point under 3 % of the time; twice the noise on the steps
    t >= 25 brings it back to about 12 %, and overshoots (about 30 %) with the exact denoiser."""
    hedging, exact = (TwoPointPosterior(sched, -0.5, 2.5, 0.15, s) for s in (0.3, 1.0))
    hot = {"temperature": 2.0, "temperature_from_t": 25}
    assert minor_share(sched, hedging) < 0.03
    assert minor_share(sched, hedging, **hot) == pytest.approx(0.12, abs=0.02)
    assert minor_share(sched, exact, **hot) == pytest.approx(0.31, abs=0.03)


def test_temperature_scales_only_the_noise_of_its_steps(sched):
    x0_hat, x_t = torch.randn(2, 3, 4, dtype=torch.float64), torch.randn(2, 3, 4, dtype=torch.float64)
    hot = DDPMSampler(sched, temperature=2.0, temperature_from_t=20)
    for t, tau in ((30, 2.0), (20, 2.0), (19, 1.0)):
        plain = DDPMSampler(sched).step(x0_hat, t, t - 1, x_t, torch.Generator().manual_seed(1))
        out = hot.step(x0_hat, t, t - 1, x_t, torch.Generator().manual_seed(1))
        torch.testing.assert_close(out.mean, plain.mean, rtol=0, atol=0)
        assert out.std == plain.std  # the sigma that scales guidance
        torch.testing.assert_close(out.prev_sample - out.mean, tau * (plain.prev_sample - plain.mean))
    model = TinyModel().eval()
    run = lambda s: s.sample(model, torch.randn(2, 6, generator=torch.Generator().manual_seed(2)), 5,  # noqa: E731
                             generator=torch.Generator().manual_seed(0), shape=(2, 3, 6))
    assert torch.equal(run(DDPMSampler(sched)), run(DDPMSampler(sched, temperature=1.0, temperature_from_t=7)))
    for bad in ({"temperature": 0.0}, {"temperature": float("nan")}, {"temperature_from_t": -1},
                {"temperature_from_t": 2.5}):
        with pytest.raises(ValueError, match="temperature"):
            DDPMSampler(sched, **bad)


def test_sample_shape_and_errors(sched):
    sampler = DDPMSampler(sched)
    model = TinyModel().eval()
    out = sampler.sample(model, torch.randn(2, 6), 3, generator=torch.Generator().manual_seed(0), shape=(2, 9, 6))
    assert out.shape == (2, 9, 6)
    with pytest.raises(ValueError):
        sampler.sample(model, torch.randn(2, 6), 3, shape=(3, 4, 6))
    with pytest.raises(ValueError):
        DDPMSampler(sched, spacing="uniform")


def test_sampler_settings_are_the_samplers_defaults_and_travel_whole(sched):
    from dataclasses import replace

    from primal.diffusion.settings import SamplerSettings, sampler_settings

    s = SamplerSettings()
    plain = DDPMSampler(sched)
    assert (plain.spacing, plain.temperature, plain.temperature_from_t) == (s.spacing, s.temperature,
                                                                            s.temperature_from_t)
    assert s.num_steps is None  # the model's own T
    hot = DDPMSampler.from_settings(sched, SamplerSettings(spacing="linspace", temperature=2, temperature_from_t=25))
    assert (hot.spacing, hot.temperature, hot.temperature_from_t) == ("linspace", 2.0, 25)
    assert isinstance(SamplerSettings(temperature=2).temperature, float)  # YAML's 2 -> 2.0
    # a whole block, a mapping of its fields, or keywords (None keeps the base's)
    base = SamplerSettings(**{"num_steps": 10, "spacing": "linspace"})
    assert sampler_settings(base, num_steps=None, temperature=1.5) == replace(base, temperature=1.5)
    assert sampler_settings({"num_steps": 3}) == SamplerSettings(num_steps=3)
    assert sampler_settings() == s
    assert SamplerSettings.pick({"num_steps": 4, "seed": 0, "spacing": "leading"}) == SamplerSettings(4, "leading")
    with pytest.raises(TypeError):
        SamplerSettings(**{"num_steps": 4, "seed": 0})  # a sampler block holds only its fields
    with pytest.raises(TypeError):
        sampler_settings(10)
    for bad, what in (({"num_steps": 0}, "num_steps"), ({"num_steps": True}, "num_steps"),
                      ({"spacing": "uniform"}, "spacing"), ({"temperature": -1.0}, "temperature"),
                      ({"temperature_from_t": 1.5}, "temperature_from_t")):
        with pytest.raises(ValueError, match=what):
            SamplerSettings(**bad)
