"""InContext conditioned on a history of clean states (model.history, docs/models.md#history): which past
states it reads, how it trains (windows judged at their seed, the condition in the seed's frame) and rolls
out, and that the paper's model (history 1) is the model it always was."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from primal.body.models import MannequinBody
from primal.body.rotations import aa_to_mat
from primal.data.dataset import window_weights
from primal.data.store import MotionStore, write_split
from primal.diffusion.sampler import DDPMSampler
from primal.diffusion.schedule import NoiseSchedule
from primal.models.registry import build_network
from primal.motion.layout import LAYOUT
from primal.motion.states import make_windows, reframe_states
from primal.rollout.generator import Rollout, RolloutConfig
from primal.train.module import MotorModule
from test_start_windows import stand_then_walk
from test_train import BODY, TINY, fake_batch

HISTORY = {"horizon": 15, "history": 15, "history_stride": 7}


def test_the_paper_model_has_no_history_tokens_and_its_weights_are_unchanged():
    torch.manual_seed(0)
    plain = build_network({**TINY, "horizon": 15})
    torch.manual_seed(0)
    one = build_network({**TINY, "horizon": 15, "history": 1, "history_stride": 1})
    assert one.cond_tokens == 1 and not hasattr(one, "past_emb")
    assert plain.state_dict().keys() == one.state_dict().keys()
    assert all(torch.equal(a, b) for a, b in zip(plain.state_dict().values(), one.state_dict().values()))


def test_a_history_model_reads_the_seed_and_the_states_its_stride_picks():
    torch.manual_seed(0)
    model = build_network({**TINY, **HISTORY}).eval()
    assert model.past == [0, 7] and model.cond_tokens == 3
    g = torch.Generator().manual_seed(1)
    x, hist = torch.randn(2, 15, LAYOUT.dim, generator=g), torch.randn(2, 15, LAYOUT.dim, generator=g)
    t = torch.tensor([3, 40])
    with torch.no_grad():
        out = model(x, t, hist)
        assert out.shape == (2, 15, LAYOUT.dim)
        for k, read in ((0, True), (7, True), (14, True), (3, False), (13, False)):
            other = hist.clone()
            other[:, k] += 1.0
            assert (not torch.allclose(model(x, t, other), out)) == read, k
    with pytest.raises(ValueError, match=r"history 15 takes a condition of shape \(B, 15, D\)"):
        model(x, t, hist[:, -1])


def test_history_windows_are_weighed_at_their_seed(tmp_path):
    """A window of H - 1 + N states is judged by its seed (state H - 1): its weight is that of the
    seed-first window starting H - 1 frames later."""
    write_split(tmp_path / "train", [stand_then_walk(), stand_then_walk(90, sequence=1)])
    store = MotionStore(tmp_path / "train")
    seed_first = window_weights(store, 16, start=5.0, slow_walk=3.0)
    history = window_weights(store, 30, start=5.0, slow_walk=3.0, seed_index=14)
    first, second = seed_first[:120 - 15], seed_first[120 - 15:]
    assert np.array_equal(history, np.concatenate([first[14:], second[14:]]))
    assert (history == 5.0).any()


def test_a_history_module_conditions_on_the_window_before_the_seed_in_the_seeds_frame():
    module = MotorModule({**TINY, "horizon": 8, "history": 4, "history_stride": 1}, {"max_steps": 10}, BODY)
    assert (module.history, module.seed_index, module.window_states, module.loaded_states) == (4, 3, 11, 11)
    batch = fake_batch(b=3, frames=12)
    x0 = make_windows(module.body, batch["betas"], batch["transl"], aa_to_mat(batch["pose"]))
    seen = {}

    def record(x_t, t, condition):
        seen["x_t"], seen["condition"] = x_t, condition
        return x_t
    module.denoise = record
    losses = module.losses(x0, batch["betas"], torch.Generator().manual_seed(0))
    assert torch.isfinite(losses["loss"])
    expected = reframe_states(x0, batch["betas"], module.body, 3)
    assert seen["x_t"].shape == (3, 8, LAYOUT.dim)
    assert torch.allclose(seen["condition"], expected[:, :4])  # raw states (train.normalize off)
    with pytest.raises(ValueError, match="self_seed needs a model conditioned on the seed alone"):
        MotorModule({**TINY, "horizon": 8, "history": 4}, {"max_steps": 10, "self_seed": {"prob": 0.5}}, BODY)


def test_a_history_model_rolls_out_from_its_history_frames():
    torch.manual_seed(0)
    model = build_network({**TINY, **HISTORY}).eval()
    body = MannequinBody()
    ro = Rollout(model, DDPMSampler(NoiseSchedule(50)), body, RolloutConfig(num_steps=2))
    assert ro.required_frames == 16
    batch = fake_batch(b=2, frames=16)
    out = ro.generate(batch["transl"], aa_to_mat(batch["pose"]), batch["betas"], 40, torch.Generator().manual_seed(0))
    assert out.joints.shape == (2, 40, 22, 3) and torch.isfinite(out.joints).all()


def test_adaptors_refuse_a_base_with_a_history():
    from primal.models.adapt import build_adaptor

    base = build_network({**TINY, **HISTORY})
    with pytest.raises(ValueError, match="history 1"):
        build_adaptor(base, "controlnet", "target")


def test_a_run_with_a_history_names_it_and_the_papers_run_does_not():
    from test_train import compose

    from primal.stages.pretraining import module_kwargs

    assert "history" not in module_kwargs(compose("config", "profile=smoke"))["model"]
    model = module_kwargs(compose("config", "profile=smoke", "model.history=15", "model.history_stride=7"))["model"]
    assert (model["history"], model["history_stride"]) == (15, 7)
