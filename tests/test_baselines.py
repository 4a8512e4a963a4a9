"""Baselines (docs/models.md#baselines): DiP- and DART-style models, their training steps, and the shared rollout."""
from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from fakes import fake_workspace, smoke_checkpoint
from test_rollout import FakeSampler, initial_frames
from test_train import BODY, fake_batch

from primal.body.models import MannequinBody
from primal.body.rotations import aa_to_mat
from primal.models.baselines import DARTModel, DiPDenoiser
from primal.models.registry import build_network, training_module
from primal.motion import canonical as cn
from primal.motion.layout import LAYOUT
from primal.motion.states import make_windows
from primal.rollout.generator import Rollout, RolloutConfig
from primal.rollout.guidance import GuidanceTarget
from primal.rollout.impulses import apply_impulse, load_impulses
from primal.motion.states import reframe_states
from primal.train.baseline_modules import DARTModule, DiPModule
from primal.train.module import load_module

ROOT = Path(__file__).resolve().parents[1]
D = LAYOUT.dim
TINY = {"d_model": 32, "depth": 2, "heads": 2, "ff": 64, "dropout": 0.0}
DIP = {"kind": "dip", **TINY, "history": 4, "future": 6}
DART = {"kind": "dart", **TINY, "latent_dim": 8}
TRAIN = {"max_steps": 10, "num_timesteps": 10}


@pytest.fixture(scope="module")
def body():
    return MannequinBody()


def test_reframe_states_equals_canonicalizing_at_that_state(body):
    batch = fake_batch(b=3, frames=12)
    rot = aa_to_mat(batch["pose"])
    full = make_windows(body, batch["betas"], batch["transl"], rot)  # frame of state 0
    for k in (1, 4, 10):
        direct = make_windows(body, batch["betas"], batch["transl"][:, k:], rot[:, k:])  # frame of state k
        torch.testing.assert_close(reframe_states(full, batch["betas"], body, k)[:, k:], direct,
                                   atol=2e-6, rtol=0)


def test_model_shapes_and_conditioning():
    torch.manual_seed(0)
    dip = build_network(DIP).eval()
    assert isinstance(dip, DiPDenoiser) and (dip.history, dip.horizon, dip.includes_seed) == (4, 6, False)
    x_t, t, hist = torch.randn(2, 6, D), torch.tensor([0, 9]), torch.randn(2, 4, D)
    out = dip(x_t, t, hist)
    assert out.shape == (2, 6, D)
    assert not torch.allclose(out, dip(x_t, t, hist + 0.1))  # the history conditions it
    with pytest.raises(ValueError, match="4 history and 6 future"):
        dip(x_t, t, hist[:, :3])
    dart = build_network(DART).eval()
    assert isinstance(dart, DARTModel) and (dart.history, dart.horizon, dart.latent_shape) == (2, 8, (1, 8))
    mu, logvar = dart.vae.encode(torch.randn(2, 2, D), torch.randn(2, 8, D))
    assert mu.shape == logvar.shape == (2, 1, 8)
    assert dart.decode(mu, torch.randn(2, 2, D)).shape == (2, 8, D)
    assert dart.denoiser(mu, t, torch.randn(2, 2, D)).shape == (2, 1, 8)
    with pytest.raises(ValueError, match="unknown dip config keys"):
        build_network({**DIP, "latent_dim": 3})


@pytest.mark.parametrize("model", [DIP, DART], ids=["dip", "dart"])
def test_one_training_step(model):
    torch.manual_seed(0)
    module = training_module(model["kind"])(dict(model), dict(TRAIN), dict(BODY))
    assert module.window_states == model.get("history", 2) + model.get("future", 8)
    opt = module.configure_optimizers()
    before = [p.detach().clone() for p in module.model.parameters()]
    loss = module.training_step(fake_batch(frames=module.window_states + 1), 0)
    loss.backward()
    opt.step()
    assert torch.isfinite(loss)
    assert any(not torch.equal(a, p) for a, p in zip(before, module.model.parameters()))
    with pytest.raises(ValueError, match="expected windows of"):
        module.training_step(fake_batch(frames=module.window_states), 0)


def test_dart_vae_reconstructs_fixed_batch_better_after_training():
    torch.manual_seed(0)
    module = DARTModule({**DART, "d_model": 64, "ff": 128}, {**TRAIN, "lr": 2e-3, "shape_noise": 0.0}, dict(BODY))
    batch = fake_batch(b=4, frames=11, seed=3)
    x0, betas = make_windows(module.body, batch["betas"], batch["transl"], aa_to_mat(batch["pose"])), batch["betas"]

    def reconstruction_error() -> float:
        module.eval()
        with torch.no_grad():
            hist, fut = module.split(x0, betas)
            mu, _ = module.model.vae.encode(hist, fut)
            err = torch.nn.functional.mse_loss(module.model.vae.decode(mu, hist), fut).item()
        module.train()
        return err

    first = reconstruction_error()
    opt = module.configure_optimizers()
    for step in range(60):
        opt.zero_grad()
        losses = module.losses(x0, betas, torch.Generator().manual_seed(step))
        losses["loss"].backward()
        opt.step()
    assert torch.isfinite(losses["latent"]) and losses["kl"] > 0
    assert reconstruction_error() < 0.2 * first


# --- the rollout with a history of H states (fakes, no training) ----------------------------------
class HistoryGlide:
    """A baseline-like fake: conditioned on H history states, returns N new states that glide on
    with the seed's pelvis velocity (the seed being the last history state). Records the history."""

    includes_seed = False
    dim_state = D

    def __init__(self, history: int, future: int):
        self.history, self.horizon = history, future
        self.seen: list[torch.Tensor] = []

    def __call__(self, x_t, t, hist):
        assert hist.shape[1:] == (self.history, D)
        if not self.seen or not torch.equal(self.seen[-1], hist):
            self.seen.append(hist.clone())
        seed = hist[:, -1]
        i = torch.arange(1, self.horizon + 1, dtype=seed.dtype)[None, :, None]
        v = LAYOUT.get_vels(seed)[:, None, 0]  # (B, 1, 3)
        x = seed[:, None].repeat(1, self.horizon, 1)
        x[..., LAYOUT.transl] += i * v
        x[..., LAYOUT.joints] += (i * v).repeat(1, 1, 22)
        return x


def history_inputs(body, b, h, speed=0.03):
    """H + 1 world frames walking forward (along each body's facing) at ``speed`` m/frame."""
    transl, rot, betas = initial_frames(body, b, speed=speed)
    step = transl[:, 1] - transl[:, 0]
    k = torch.arange(h + 1, dtype=transl.dtype)[None, :, None]
    return transl[:, :1] + k * step[:, None], rot[:, :1].repeat(1, h + 1, 1, 1, 1), betas


@pytest.mark.parametrize("h,n", [(3, 5), (6, 2)])  # history within one segment, and spanning segments
def test_rollout_with_history(body, h, n):
    transl, rot, betas = history_inputs(body, 2, h)
    model = HistoryGlide(h, n)
    ro = Rollout(model, FakeSampler(), body, RolloutConfig(num_steps=1))
    assert ro.required_frames == h + 1 and ro.frames_per_segment == n
    with pytest.raises(ValueError, match=f"init_transl \\(B, {h + 1}, 3\\)"):
        next(ro.segments(transl[:, :2], rot[:, :2], betas, 10))
    frames = 23
    segs = list(ro.segments(transl, rot, betas, frames))
    res = ro.generate(transl, rot, betas, frames)
    assert res.joints.shape == (2, frames, 22, 3) and torch.isfinite(res.joints).all()
    assert len(segs) == math.ceil(frames / n) and [s.start for s in segs] == list(range(0, frames, n))
    # output frame 0 is the seed: input frame H-1, lifted to 1 cm like the whole input
    j_in = body.joints_from_rotmats(betas[:, None], transl, rot)
    lift = 0.01 - j_in[..., 1].flatten(1).amin(1)
    torch.testing.assert_close(res.transl[:, 0], transl[:, h - 1] + torch.stack(
        [torch.zeros(2), lift, torch.zeros(2)], -1), atol=1e-5, rtol=0)
    for seg in segs:
        hist = seg.history
        assert hist.shape == (2, h, D) and torch.equal(seg.seed, hist[:, -1]) and torch.equal(seg.states[:, 0], seg.seed)
        j = LAYOUT.get_joints(hist[:, -1])  # canonical in the frame of its last state
        torch.testing.assert_close(j[:, 0], torch.zeros(2, 3), atol=1e-5, rtol=0)
        assert (j[:, 1, 2] - j[:, 2, 2]).abs().max() < 1e-5 and (j[:, 1, 0] > j[:, 2, 0]).all()
        # the history is the last H frames of the timeline: input frames, then generated ones
        w_hist = cn.points_to_world(LAYOUT.get_joints(hist), seg.frame)  # (B, H, 22, 3)
        up = torch.stack([torch.zeros(2), lift, torch.zeros(2)], -1)[:, None, None]
        timeline = torch.cat([j_in[:, :h - 1] + up, res.joints], 1)  # input frames 0..H-2, then the output
        torch.testing.assert_close(w_hist, timeline[:, seg.start: seg.start + h], atol=2e-5, rtol=0)
    # the glide goes on at the input's speed
    pel = res.joints[:, :, 0, [0, 2]]
    torch.testing.assert_close((pel[:, 1:] - pel[:, :-1]).norm(dim=-1), torch.full((2, frames - 1), 0.03),
                               atol=1e-4, rtol=0)


def test_impulse_on_all_history_frames_of_the_first_segment(body):
    h = 3
    transl, rot, betas = history_inputs(body, 2, h)
    kick = load_impulses(ROOT / "conf/control/impulses.yaml")["left_kick"]
    runs = {}
    for imp in (None, kick):
        model = HistoryGlide(h, 4)
        segs = list(Rollout(model, FakeSampler(), body, RolloutConfig(num_steps=1)).segments(
            transl, rot, betas, 12, impulse=imp))
        runs[imp is None] = [s.history for s in segs]
    plain, kicked = runs[True], runs[False]
    expect = torch.stack([apply_impulse(plain[0][:, k], kick) for k in range(h)], 1)
    torch.testing.assert_close(kicked[0], expect, atol=0, rtol=0)
    torch.testing.assert_close(LAYOUT.get_vels(kicked[0] - plain[0])[:, :, 4, 2], torch.full((2, h), 0.5))
    # once: the glide carries the kicked velocity channel on, the next history is not kicked again
    torch.testing.assert_close(LAYOUT.get_vels(kicked[1] - plain[1])[:, :, 4, 2], torch.full((2, h), 0.5),
                               atol=1e-5, rtol=0)


# --- a trained checkpoint through pipelines/pretrain.py and load_generator -----------------------
def pretrain(tmp: Path, model: str, steps: int = 6) -> Path:
    return smoke_checkpoint(tmp, model, steps, f"model={model}", "train.ckpt_every=3", "train.batch_size=4",
                            f"train.variant={model}")


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return fake_workspace(tmp_path_factory.mktemp("baselines"))


@pytest.mark.slow
@pytest.mark.parametrize("kind,cls,history,future", [("dip", DiPModule, 4, 10), ("dart", DARTModule, 2, 8)])
def test_pretrained_baseline_rolls_out(store, body, kind, cls, history, future):
    from primal.rollout.factory import load_generator

    ckpt = pretrain(store, kind)
    module = load_module(str(ckpt))
    assert type(module) is cls
    assert (module.model_cfg.history, module.model_cfg.future, module.cfg.num_timesteps) == (history, future, 10)
    gen = load_generator(str(ckpt))
    assert gen.required_frames == history + 1 and gen.cfg.num_steps == 10 and gen.frames_per_segment == future
    with pytest.warns(UserWarning, match="capped at 10"):
        assert load_generator(str(ckpt), num_steps=50).cfg.num_steps == 10

    # initial chunks: the first required_frames frames of real (fake-store) test sequences
    from primal.data.store import MotionStore

    test = MotionStore(store / "store" / "test")
    f = gen.required_frames
    starts = [int(o) for o in test.offsets[:2]]
    transl = torch.stack([torch.from_numpy(test.transl[s:s + f].copy()) for s in starts])
    rot = aa_to_mat(torch.stack([torch.from_numpy(test.pose[s:s + f].copy()) for s in starts]))
    betas = torch.randn(2, 16, generator=torch.Generator().manual_seed(0))
    kick = load_impulses(ROOT / "conf/control/impulses.yaml")["run_forward"]
    num_frames = 2 * future + 3
    res = {imp is None: gen.generate(transl, rot, betas, num_frames, torch.Generator().manual_seed(0), impulse=imp)
           for imp in (None, kick)}
    for r in res.values():
        assert r.joints.shape == (2, num_frames, 22, 3)
        assert all(torch.isfinite(x).all() for x in (r.transl, r.rotations, r.joints))
        assert r.timing["segments"] == 3
    assert not torch.allclose(res[True].joints[:, 1:], res[False].joints[:, 1:])  # the impulse reaches the model
    if kind == "dart":
        with pytest.raises(NotImplementedError, match="DART"):
            gen.generate(transl, rot, betas, 5, guidance_schedule=GuidanceTarget(velocity=torch.zeros(2, 3)))
    else:  # DiP's chain is a DDPM over states: CBG applies as for PRIMAL
        g = gen.generate(transl, rot, betas, 5, guidance_schedule=GuidanceTarget(velocity=torch.zeros(2, 3)))
        assert torch.isfinite(g.joints).all()
