"""Training: losses, EMA, one step per variant, overfitting a fixed batch."""
from __future__ import annotations

import pytest
import torch

from primal.body.models import MannequinBody
from primal.body.rotations import aa_to_mat
from primal.motion.layout import LAYOUT
from primal.motion.states import make_windows
from primal.train.ema import EMA
from primal.train.losses import LossWeights, diffusion_losses
from primal.train.module import MotorModule

TINY = {"kind": "incontext", "d_model": 32, "depth": 2, "heads": 2, "ff": 64, "dropout": 0.0}
BODY = {"kind": "mannequin", "model_path": None, "num_betas": 16}


def fake_batch(b: int = 4, frames: int = 16, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    t = torch.linspace(0, 1, frames)
    pose = 0.2 * torch.randn(b, 1, 22, 3, generator=g) + 0.1 * torch.sin(6 * t)[None, :, None, None]
    transl = torch.randn(b, 1, 3, generator=g) + torch.stack([t, 0 * t + 0.9, 0.5 * t], -1)[None]
    return {"transl": transl, "pose": pose, "betas": torch.randn(b, 16, generator=g)}


def test_fk_losses_zero_when_prediction_is_target():
    body = MannequinBody()
    batch = fake_batch()
    x0 = make_windows(body, batch["betas"], batch["transl"], aa_to_mat(batch["pose"]))
    losses = diffusion_losses(x0, x0, batch["betas"], body)
    for k in ("simple", "fk", "fkv"):
        assert losses[k].item() < 1e-10, k


def test_the_standardised_fk_scale_weighs_the_fk_terms_only_on_standardised_states():
    body = MannequinBody()
    batch = fake_batch()
    x0 = make_windows(body, batch["betas"], batch["transl"], aa_to_mat(batch["pose"]))
    x0_hat = x0 + 0.01 * torch.randn(x0.shape, generator=torch.Generator().manual_seed(1))
    w = LossWeights(fk=1.0, fkv=2.0, standardised_fk_scale=30.0)
    raw = diffusion_losses(x0_hat, x0, batch["betas"], body, w)
    assert raw["loss"] == pytest.approx(float(raw["simple"] + raw["fk"] + 2 * raw["fkv"]))  # raw states: the paper's
    std = torch.full((x0.shape[-1],), 0.5)
    z = diffusion_losses(x0_hat, x0, batch["betas"], body, w, channel_std=std)
    assert z["simple"] == pytest.approx(4 * float(raw["simple"]))
    assert z["fk"] == pytest.approx(float(raw["fk"])) and z["fkv"] == pytest.approx(float(raw["fkv"]))
    assert z["loss"] == pytest.approx(float(z["simple"] + 30 * (z["fk"] + 2 * z["fkv"])))


def test_the_foot_contact_term_penalises_only_feet_the_data_plants():
    """MDM's contact term (off by default, as in the paper): zero for a prediction equal to the data;
    a predicted foot that slides where the data's stands is penalised by its squared velocity."""
    body = MannequinBody()
    batch = fake_batch(b=1)
    batch["transl"][:] = batch["transl"][:, :1]           # the body stands: both feet planted
    batch["pose"][:] = batch["pose"][:, :1]
    x0 = make_windows(body, batch["betas"], batch["transl"], aa_to_mat(batch["pose"]))
    assert "contact" not in diffusion_losses(x0, x0, batch["betas"], body)   # paper default: no term
    w = LossWeights(foot_contact=10.0)
    exact = diffusion_losses(x0, x0, batch["betas"], body, w)
    assert exact["contact"].item() < 1e-12 and exact["loss"].item() < 1e-8
    drift = torch.zeros(1, x0.shape[1], 3)
    drift[..., 0] = 0.01 * torch.arange(x0.shape[1])       # the predicted body slides 1 cm/frame: so do its feet
    slide = LAYOUT.replace(x0, "transl", LAYOUT.get_transl(x0) + drift)
    slid = diffusion_losses(slide, x0, batch["betas"], body, w)
    assert slid["contact"].item() == pytest.approx(0.01 ** 2 / 3, rel=1e-3)  # x of 3 coordinates, both feet planted
    assert slid["loss"].item() == pytest.approx(float(slid["simple"] + slid["fk"] + slid["fkv"] + 10 * slid["contact"]),
                                                rel=1e-5)


def test_ema_update_rule():
    model = torch.nn.Linear(3, 2)
    ema = EMA(model, decay=0.9, start_step=2)
    with torch.no_grad():
        model.weight.fill_(1.0)
    ema.update(model, step=0)  # before start: copies
    assert torch.equal(ema.model.weight, model.weight)
    with torch.no_grad():
        model.weight.fill_(3.0)
    ema.update(model, step=2)
    assert torch.allclose(ema.model.weight, torch.full_like(model.weight, 0.9 * 1.0 + 0.1 * 3.0))


@pytest.mark.parametrize("kind", ["incontext", "adaln"])
@pytest.mark.parametrize("horizon", [8, 15])
def test_one_training_step(kind, horizon):
    torch.manual_seed(0)
    module = MotorModule({**TINY, "kind": kind, "horizon": horizon}, {"max_steps": 10}, BODY)
    opt = module.configure_optimizers()
    batch = fake_batch(frames=horizon + 1)
    loss = module.training_step(batch, 0)
    loss.backward()
    opt.step()
    opt.zero_grad()
    with torch.no_grad():  # the same step seed: the same noise and timesteps, so the same objective
        after = module.training_step(batch, 0)
    assert torch.isfinite(loss) and after < loss


def test_tiny_model_overfits_fixed_batch():
    torch.manual_seed(0)
    module = MotorModule({**TINY, "d_model": 64, "ff": 128}, {"max_steps": 400, "lr": 2e-3, "shape_noise": 0.0}, BODY)
    opt = module.configure_optimizers()
    batch = fake_batch(b=2)
    # fix the step index so the noise and timesteps stay the same: the batch is truly fixed
    first = None
    for _ in range(300):
        opt.zero_grad()
        loss = module.training_step(batch, 0)
        loss.backward()
        opt.step()
        first = first if first is not None else loss.item()
    assert loss.item() < first / 10, (first, loss.item())


def test_self_seeded_windows_follow_the_models_own_seed():
    """prob = 1: every window is the next segment of the loaded 2N frames, conditioned on the seed
    the model's own rollout of the first segment hands on (the rollout's next seed, exactly)."""
    from primal.rollout.generator import Rollout, RolloutConfig

    torch.manual_seed(0)
    module = MotorModule({**TINY, "horizon": 8}, {"max_steps": 10, "self_seed": {"prob": 1.0, "start_frac": 0.0,
                                                                                 "num_steps": 2}}, BODY)
    assert module.self_seeding and module.loaded_states == 15
    batch = fake_batch(b=3, frames=16)
    betas = batch["betas"]
    x0 = make_windows(module.body, betas, batch["transl"][:, :9], aa_to_mat(batch["pose"][:, :9]))
    g = torch.Generator().manual_seed(1)
    windows, seeds, share = module.self_seeded(batch, x0, betas, g, torch.Generator().manual_seed(2))
    assert float(share) == 1.0 and module.model.training  # training mode restored
    assert torch.allclose(windows, make_windows(module.body, betas, batch["transl"][:, 7:], aa_to_mat(batch["pose"][:, 7:])))
    rollout = Rollout(module.model.eval(), module.make_sampler(), module.body,
                      RolloutConfig(num_steps=2, initial_height=None))
    segs = rollout.segments(batch["transl"][:, :2], aa_to_mat(batch["pose"][:, :2]), betas, 8,
                            generator=torch.Generator().manual_seed(2))
    first, second = next(segs), next(segs)
    assert torch.allclose(seeds, rollout.next_seed(first, betas)) and torch.allclose(seeds, second.seed, atol=1e-6)
    assert not torch.allclose(seeds, windows[:, 0], atol=1e-3)  # the model's seed, not the data's
    module.train()
    loss = module.training_step(batch, 0)
    assert torch.isfinite(loss)


def test_seed_noise_blurs_the_training_condition_only():
    """``seed_noise`` draws after the step's other draws: off, a step's loss is the paper's to the bit;
    on, the training loss moves while the eval-mode loss (validation's) stays the plain one."""
    batch, step = fake_batch(frames=9), lambda m: m.training_step(batch, 0)
    plain = MotorModule({**TINY, "horizon": 8}, {"max_steps": 10, "normalize": True}, BODY)
    noisy = MotorModule({**TINY, "horizon": 8}, {"max_steps": 10, "normalize": True, "seed_noise": 0.5}, BODY)
    noisy.load_state_dict(plain.state_dict())
    off = MotorModule({**TINY, "horizon": 8}, {"max_steps": 10, "normalize": True, "seed_noise": 0.0}, BODY)
    off.load_state_dict(plain.state_dict())
    with torch.no_grad():
        assert torch.equal(step(off), step(plain))
        assert not torch.allclose(step(noisy), step(plain))
        x0, betas = torch.randn(3, 8, 267), torch.zeros(3, 16)
        losses = [m.eval().losses(x0, betas, torch.Generator().manual_seed(3))["loss"] for m in (plain, noisy)]
    assert torch.equal(*losses)


def test_self_seeding_off_loads_one_window():
    module = MotorModule({**TINY, "horizon": 8}, {"max_steps": 10}, BODY)
    assert not module.self_seeding and module.loaded_states == 8


def test_the_cosine_lr_schedule_decays_to_its_floor_and_constant_is_the_default():
    assert isinstance(MotorModule(TINY, {"max_steps": 10}, BODY).configure_optimizers(), torch.optim.AdamW)
    module = MotorModule(TINY, {"max_steps": 10, "lr": 1e-3, "lr_schedule": "cosine", "lr_min_ratio": 0.2}, BODY)
    out = module.configure_optimizers()
    opt, sched = out["optimizer"], out["lr_scheduler"]["scheduler"]
    assert out["lr_scheduler"]["interval"] == "step"
    lrs = []
    for _ in range(12):
        lrs.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    assert lrs[0] == pytest.approx(1e-3) and lrs[5] == pytest.approx(1e-3 * (0.2 + 0.8 * 0.5))
    assert lrs[10] == pytest.approx(2e-4) and lrs[11] == pytest.approx(2e-4)  # held after max_steps
    assert all(a >= b for a, b in zip(lrs, lrs[1:]))
    with pytest.raises(ValueError, match="lr_schedule"):
        MotorModule(TINY, {"max_steps": 10, "lr_schedule": "linear"}, BODY)


# --- the pretraining stage (primal.stages.pretraining, primal.stages.training) ----------------------------
def compose(name: str, *overrides: str):
    from pathlib import Path

    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(str(Path(__file__).resolve().parents[1] / "conf"), version_base="1.3"):
        return hydra_compose(name, overrides=list(overrides))


def test_the_module_kwargs_of_the_smoke_profile_keep_their_content_and_order():
    """Checkpoints and run identities hold these kwargs: a refactor must not change a key, its place
    or a value's type (json.dumps keeps the order)."""
    import json

    from primal.stages.pretraining import TrainSettings, module_kwargs

    cfg = compose("config", "profile=smoke")
    kwargs = module_kwargs(cfg)
    assert json.dumps(kwargs) == json.dumps({
        "model": {"kind": "incontext", "d_model": 32, "depth": 2, "heads": 2, "ff": 64, "dropout": 0.1, "horizon": 15,
                  "num_timesteps": 50},
        "train": {"lr": 0.0001, "lr_schedule": "constant", "lr_min_ratio": 0.0, "adam_betas": [0.9, 0.999],
                  "weight_decay": 0.01, "max_steps": 6, "ema_decay": 0.999, "ema_start_frac": 0.05, "shape_noise": 1.0,
                  "seed_noise": 0.0, "loss": {"fk": 1.0, "fkv": 1.0, "standardised_fk_scale": 1.0, "foot_contact": 0.0,
                           "contact_speed": 0.005},
                  "self_seed": {"prob": 0.0, "start_frac": 0.2, "num_steps": 5}, "normalize": True, "seed": 0,
                  "vel_scale": 1.0, "num_timesteps": 50},
        "body": {"kind": "mannequin", "model_path": None, "num_betas": 16}})
    assert module_kwargs(cfg, TrainSettings.from_cfg(cfg)) == kwargs
    # a value keeps the config's type (an int lr stays an int: its checkpoint is that run's)
    assert module_kwargs(compose("config", "profile=smoke", "train.lr=1"))["train"]["lr"] == 1
    assert type(module_kwargs(compose("config", "profile=smoke", "train.lr=1"))["train"]["lr"]) is int
    dip = module_kwargs(compose("config", "profile=smoke", "model=dip"))["model"]  # a baseline's windows and chain
    assert dip == {"kind": "dip", "d_model": 32, "depth": 2, "heads": 2, "ff": 64, "dropout": 0.1, "num_timesteps": 10,
                   "history": 4, "future": 10}


def test_settings_are_the_config_groups_keys_exactly():
    from dataclasses import fields

    from omegaconf import OmegaConf

    from primal.stages.adaptation import AdaptSettings
    from primal.stages.classifier import ClassifierSettings
    from primal.stages.pretraining import TrainSettings
    from primal.stages.training import settings_of

    cfg = compose("config", "profile=cpu")
    t = TrainSettings.from_cfg(cfg)
    assert [f.name for f in fields(t)] == list(cfg.train) and t.variant == "incontext_15f"
    assert t.hardware("cuda:0")["accelerator"] == "gpu" and t.hardware("cpu")["accelerator"] == "cpu"
    a = AdaptSettings.from_cfg(compose("adaptation", "profile=cpu", "adapt.control=target"))
    assert (a.batch_size, a.max_steps, a.variant) == (32, 500, "controlnet_target")
    c = ClassifierSettings.from_cfg(compose("classifier", "profile=smoke"))
    assert c.steps == 4 and c.d_model == 16
    with pytest.raises(ValueError, match=r"unknown keys \['lr_typo'\]"):
        settings_of(TrainSettings, OmegaConf.create({**OmegaConf.to_container(cfg.train, resolve=True), "lr_typo": 1.0}))
    partial = OmegaConf.create({k: v for k, v in OmegaConf.to_container(cfg.train, resolve=True).items() if k != "lr"})
    with pytest.raises(ValueError, match=r"no value for \['lr'\]"):
        settings_of(TrainSettings, partial)


def test_the_classifier_settings_feed_train_classifier_by_name():
    import inspect

    from primal.eval.action_classifier import train_classifier
    from primal.stages.classifier import ClassifierSettings

    params = inspect.signature(train_classifier).parameters
    assert all(params[k].kind is inspect.Parameter.KEYWORD_ONLY for k in ClassifierSettings.TRAINING)
    assert set(params) - set(ClassifierSettings.TRAINING) == {"joints_list", "labels", "num_labels", "seed", "progress"}


def test_resume_point_resumes_only_the_same_run_and_clears_the_folder_otherwise(tmp_path, capsys):
    from primal.stages.training import RUN_IDENTITY, resume_point, write_identity

    ckpt = tmp_path / "ckpt"
    identity = {"module": {"train": {"lr": 0.1}}, "data": "abc"}
    assert resume_point(ckpt, True, 10, identity) is None and not ckpt.exists()  # fresh: nothing left behind
    write_identity(ckpt, identity)
    torch.save({"global_step": 4}, ckpt / "last.ckpt")
    assert resume_point(ckpt, True, 10, identity) == str(ckpt / "last.ckpt")
    assert resume_point(ckpt, True, 4, identity) == str(ckpt / "last.ckpt")  # at its last step: nothing to train
    assert resume_point(ckpt, True, 3, identity) is None and not ckpt.exists()
    assert "4 steps trained, more than max_steps=3: not resumed" in capsys.readouterr().out
    write_identity(ckpt, identity)
    torch.save({"global_step": 4}, ckpt / "last.ckpt")
    assert resume_point(ckpt, True, 10, {**identity, "data": "xyz"}) is None and not ckpt.exists()
    assert "trained with other settings than this run's (run.json differs): not resumed" in capsys.readouterr().out
    write_identity(ckpt, identity)
    torch.save({"global_step": 4}, ckpt / "last.ckpt")
    assert resume_point(ckpt, False, 10, identity) is None and not ckpt.exists()  # resume off: afresh, quietly
    assert capsys.readouterr().out == ""
    write_identity(ckpt, identity)
    (ckpt / RUN_IDENTITY).unlink()
    torch.save({"global_step": 4}, ckpt / "last.ckpt")
    assert resume_point(ckpt, True, 10, identity) is None
    assert "run.json missing" in capsys.readouterr().out


def test_the_run_identity_is_written_at_fit_start_on_rank_zero_only(tmp_path):
    import json
    from types import SimpleNamespace

    from primal.stages.training import RUN_IDENTITY, write_identity
    from primal.train.callbacks import AtFitStart

    cb = AtFitStart(lambda: write_identity(tmp_path / "ckpt", {"b": 1, "a": (1, 2)}))
    cb.on_fit_start(SimpleNamespace(is_global_zero=False), None)
    assert not (tmp_path / "ckpt").exists()
    cb.on_fit_start(SimpleNamespace(is_global_zero=True), None)
    assert json.loads((tmp_path / "ckpt" / RUN_IDENTITY).read_text()) == {"a": [1, 2], "b": 1}
    assert cb.state_dict() == {}  # no callback state: checkpoints are the same with it as without it


def test_quiet_lightning_drops_the_tips_only():
    import logging

    from primal.train.quiet import RANK_ZERO_LOGGER, quiet_lightning

    quiet_lightning()
    quiet_lightning()
    logger = logging.getLogger(RANK_ZERO_LOGGER)
    assert len(logger.filters) == len({type(f) for f in logger.filters})  # installed once

    def passes(msg: str) -> bool:
        return all(f.filter(logging.LogRecord(RANK_ZERO_LOGGER, logging.INFO, __file__, 1, msg, None, None))
                   for f in logger.filters)

    assert not passes("💡 Tip: For seamless cloud logging and experiment tracking, try installing [litlogger]")
    assert not passes("💡 Tip: For seamless cloud uploads and versioning, try installing [litmodels]")
    assert passes("GPU available: False, used: False")


def test_the_training_body_takes_the_datas_16_betas_silently():
    import warnings

    from primal.body.models import make_body

    body = make_body("mannequin", None, 16)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        body.rest_joints(torch.zeros(2, 16))
        MotorModule(TINY, {"max_steps": 10}, BODY).body.rest_joints(torch.zeros(16))
    with pytest.warns(UserWarning, match="set body.num_betas=20"):
        body.rest_joints(torch.zeros(20))
