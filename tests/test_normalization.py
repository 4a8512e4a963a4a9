"""Per-channel state standardisation: the normaliser, the sampler on z, training with it."""
from __future__ import annotations

import pytest
import torch
from torch import nn

from primal.diffusion.sampler import DDPMSampler
from primal.diffusion.schedule import NoiseSchedule
from primal.motion.layout import LAYOUT
from primal.motion.normalization import MIN_STD, STD_FLOORS, StateNormalizer, running_statistics, std_floor


def test_normalizer_round_trip_and_floor():
    norm = StateNormalizer(3)
    norm.fit(torch.tensor([1.0, -2.0, 0.5]), torch.tensor([2.0, 0.0, 0.1]))
    assert norm.std[1] == MIN_STD  # a constant channel is not divided by zero
    x = torch.randn(4, 5, 3)
    assert torch.allclose(norm.inverse(norm(x)), x, atol=1e-5)
    assert torch.allclose(norm(torch.tensor([3.0, -2.0, 0.6])), torch.tensor([1.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="shape"):
        norm.fit(torch.zeros(2), torch.ones(2))
    with pytest.raises(ValueError, match="not finite"):
        norm.fit(torch.tensor([0.0, float("nan"), 0.0]), torch.ones(3))


def test_state_channels_are_floored_per_group_in_physical_units():
    floor = std_floor()
    assert floor.shape == (LAYOUT.dim,)
    assert (floor[LAYOUT.transl] == STD_FLOORS["transl"]).all()
    assert (floor[LAYOUT.rot6d] == STD_FLOORS["rotations"]).all()
    assert (floor[LAYOUT.joints] == STD_FLOORS["joints"]).all()
    assert (floor[LAYOUT.vels] == STD_FLOORS["velocities"]).all()
    assert torch.allclose(std_floor(vel_scale=30.0)[LAYOUT.vels], torch.tensor(STD_FLOORS["velocities"] * 30.0))
    norm = StateNormalizer(LAYOUT.dim)          # a state-sized normaliser floors by group by default
    std = torch.full((LAYOUT.dim,), 1e-4)
    std[0] = 2.0
    norm.fit(torch.zeros(LAYOUT.dim), std)
    assert norm.std[0] == 2.0 and torch.equal(norm.std[1:], floor[1:])
    norm.fit(torch.zeros(LAYOUT.dim), std, floor=0.5)   # an explicit floor wins
    assert norm.std[0] == 2.0 and (norm.std[1:] == 0.5).all()


def test_running_statistics_match_torch():
    xs = [torch.randn(8, 15, 5) * torch.arange(1, 6) + 3 for _ in range(3)]
    mean, std = running_statistics(iter(xs))
    flat = torch.cat(xs).reshape(-1, 5)
    assert torch.allclose(mean, flat.mean(0), atol=1e-5)
    assert torch.allclose(std, flat.std(0, unbiased=False), atol=1e-4)


class ConstantZ(nn.Module):
    """Predicts the same z0 whatever its input; records the condition it was given."""
    horizon, dim_state = 2, 3

    def __init__(self, z0: torch.Tensor):
        super().__init__()
        self.z0, self.normalizer, self.seen = z0, StateNormalizer(3), []

    def forward(self, x_t, t, seed):
        self.seen.append(seed.clone())
        return self.z0.expand(x_t.shape[0], -1, -1)


def test_sampler_runs_on_z_and_returns_raw_states():
    z0 = torch.tensor([[[0.5, -1.0, 2.0], [0.0, 1.0, -0.5]]])
    model = ConstantZ(z0)
    model.normalizer.fit(torch.tensor([10.0, 0.0, -1.0]), torch.tensor([2.0, 0.5, 0.1]))
    seed = torch.tensor([[12.0, 0.5, -0.9]])
    out = DDPMSampler(NoiseSchedule(50)).sample(model, seed, 10, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(out, model.normalizer.inverse(z0), atol=1e-5)  # the last step returns x0_hat
    assert torch.allclose(model.seen[0], torch.tensor([[1.0, 1.0, 1.0]]))  # the condition is normalised
    seen = []
    guided = DDPMSampler(NoiseSchedule(50)).sample(model, seed, 10, generator=torch.Generator().manual_seed(0),
                                                   guidance=lambda x0, t: seen.append(x0) or torch.zeros_like(x0))
    assert torch.allclose(seen[0], model.normalizer.inverse(z0), atol=1e-5)  # guidance sees raw states
    assert torch.allclose(guided, out)


def test_identity_statistics_change_nothing():
    from test_diffusion import TinyModel

    sampler, seed = DDPMSampler(NoiseSchedule(50)), torch.randn(3, 6)
    plain = sampler.sample(TinyModel().eval(), seed, 7, generator=torch.Generator().manual_seed(1))
    model = TinyModel().eval()
    model.normalizer = StateNormalizer(6)
    assert torch.allclose(sampler.sample(model, seed, 7, generator=torch.Generator().manual_seed(1)), plain, atol=1e-6)


def test_training_with_normalization_saves_its_statistics():
    from test_train import BODY, TINY, fake_batch

    from primal.train.module import MotorModule

    module = MotorModule({**TINY, "horizon": 8}, {"max_steps": 10, "normalize": True}, BODY)
    mean, std = torch.linspace(-1, 1, 267), torch.linspace(0.25, 2, 267)   # above every std floor
    module.fit_normalizer(mean, std)
    state = module.state_dict()
    assert torch.equal(state["model.normalizer.mean"], mean) and torch.equal(state["ema.model.normalizer.std"], std)
    loss = module.training_step(fake_batch(frames=9), 0)
    assert torch.isfinite(loss)
    fresh = MotorModule({**TINY, "horizon": 8}, {"max_steps": 10, "normalize": True}, BODY)
    fresh.load_state_dict(state)
    assert torch.equal(fresh.denoiser().normalizer.std, std)
    # a checkpoint trained under the old 1e-3 floor keeps its own statistics: loading does not re-floor them
    old = {**state, **{k: torch.full_like(v, MIN_STD) for k, v in state.items() if k.endswith("normalizer.std")}}
    fresh.load_state_dict(old)
    assert (fresh.denoiser().normalizer.std == MIN_STD).all() and (fresh.model.normalizer.std == MIN_STD).all()
