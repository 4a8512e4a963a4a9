"""Every entry point's Hydra config composes under every profile and builds what its stage builds.

No training and no data: each test composes a config with Hydra's compose API (as ``@hydra.main``
and ``primal.cli.compose`` do), resolves every interpolation, builds the networks at their configured
sizes (every model kind, the adaptors, the R-precision classifier) and the evaluation protocol
settings, and, for ``profile=paper``, checks the sizes against the paper. Sources of the paper's
numbers, cited next to each check:

- "paper §x": the paper (PRIMAL, ICCV 2025), by section;
- "SPEC §x": the facts of the paper's (unavailable) supplementary material under which its tables
  were produced, as docs/ restates them (docs/evaluation.md, docs/models.md, docs/diffusion.md).
"""
from __future__ import annotations

import functools
import importlib
import importlib.util
import pkgutil
import re
import sys
from contextlib import contextmanager
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, OmegaConf

from primal.models.registry import build_network, kinds, model_config, model_kind, training_module
from primal.motion.normalization import normalizer_of

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
PROFILES = ("smoke", "cpu", "paper")
# primary configs with a profile group: conf/config.yaml (every stage but these two), conf/adaptation.yaml
# (pipelines/{prepare_actions,adapt}.py), conf/classifier.yaml (pipelines/classifier.py)
STAGE_CONFIGS = ("config", "adaptation", "classifier")
# profile-free primary configs of the console scripts: `primal generate`, `primal demo` (the checkpoint
# carries model, body and diffusion settings)
CLI_CONFIGS = ("generate", "demo")
# the registered model kinds, read at collection (tests may register kinds of their own at run time)
MODEL_KINDS = kinds()
ACTION_LABELS = ["jump", "kick", "punch", "run", "walk"]  # SPEC §2: 5 classes, labels indexed alphabetically
PAPER_IMPULSES = {  # SPEC §6, m/frame in the canonical frame (x left, y up, z forward)
    "left_kick": [((4, 7), (0.0, 0.0, 0.5))],
    "right_kick": [((5, 8), (0.0, 0.0, 0.5))],
    "run_forward": [((0, 12, 16, 17), (0.0, 0.0, 0.5))],
    "flip_back": [((15,), (0.0, 0.0, -1.0))],
    "roll_forward": [((15, 16, 17, 18, 19), (0.0, -0.5, 0.5))],
}


@contextmanager
def _hydra():
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            yield
    finally:
        GlobalHydra.instance().clear()


def compose_cfg(name: str, *overrides: str) -> DictConfig:
    """conf/<name>.yaml + overrides, every interpolation resolved (a bad one fails here); read-only,
    composed once per (name, overrides) in this module."""
    return _composed(name, tuple(sorted(overrides)))


@functools.cache
def _composed(name: str, overrides: tuple[str, ...]) -> DictConfig:
    # `run_name` defaults to ${hydra:job.name}, which only a Hydra run sets: overridden here rather than
    # setting Hydra's global run config for the rest of the session
    extra = ["run_name=test_configs"] if name in STAGE_CONFIGS else []
    with _hydra():
        cfg = compose(name, overrides=[*extra, *overrides])
    OmegaConf.resolve(cfg)
    OmegaConf.set_readonly(cfg, True)
    return cfg


@functools.cache
def module_kwargs_fn():
    """The pretraining stage's ``module_kwargs(cfg)`` (the Lightning module's arguments), wherever
    the stage lives now: a ``primal.stages`` module, else the entry point ``pipelines/pretrain.py``."""
    import primal.stages

    stages = sorted(m.name for m in pkgutil.iter_modules(primal.stages.__path__))
    for name in [*(m for m in stages if "pretrain" in m), "training"]:  # not the adaptation stage's namesake
        if name in stages:
            mod = importlib.import_module(f"primal.stages.{name}")
            if hasattr(mod, "module_kwargs"):
                return mod.module_kwargs
    path = ROOT / "pipelines" / "pretrain.py"
    assert path.is_file(), "module_kwargs found neither in primal.stages.*pretrain* nor in pipelines/pretrain.py"
    before, folder = set(sys.modules), str(path.parent)
    sys.path.insert(0, folder)  # the entry point imports its siblings (common.py) by bare name
    try:
        spec = importlib.util.spec_from_file_location("_primal_pretrain_entry", path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(folder)
        for added in set(sys.modules) - before:  # leave no bare-named `common` behind for other tests
            if Path(getattr(sys.modules[added], "__file__", None) or "/").parent == path.parent:
                del sys.modules[added]
    assert hasattr(mod, "module_kwargs"), f"{path} has no module_kwargs: where did the pretraining stage move?"
    return mod.module_kwargs


def n_params(net) -> int:
    return sum(p.numel() for p in net.parameters())


def protocol_settings(cfg: DictConfig, protocol: str):
    from primal.stages.evaluation import settings_from_cfg

    # the action protocol's initial states are the labelled test chunks: eval.action.per_label per label
    subsets = {lab: int(cfg.eval.action.per_label) for lab in ACTION_LABELS} if protocol == "action" else None
    return settings_from_cfg(cfg, protocol, subsets)


# --- the set of configs under test -------------------------------------------------------------
def test_every_primary_config_is_tested():
    """conf/*.yaml are the primary configs; each entry point composes one of them."""
    assert {p.stem for p in CONF.glob("*.yaml")} == set(STAGE_CONFIGS + CLI_CONFIGS)
    named = set()
    for path in [*ROOT.glob("pipelines/*.py"), *(ROOT / "src" / "primal").rglob("*.py")]:
        named |= set(re.findall(r"config_name\s*=\s*[\"'](\w+)[\"']", path.read_text()))
    assert named and named <= set(STAGE_CONFIGS + CLI_CONFIGS), named
    assert {p.stem for p in (CONF / "profile").glob("*.yaml")} == set(PROFILES)
    assert {p.stem for p in (CONF / "model").glob("*.yaml")} == set(MODEL_KINDS)  # one conf/model/<kind>.yaml each


# --- every profile: compose, resolve, build ---------------------------------------------------
@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("name", STAGE_CONFIGS)
def test_stage_config_composes(name, profile):
    cfg = compose_cfg(name, f"profile={profile}")
    assert cfg.profile_name == profile
    assert cfg.model.kind == "incontext" and cfg.data.horizon == 15
    # initial states come from the test subsets only (SPEC §2: HumanEva and SFU never train)
    assert not set(cfg.data.train_subsets) & set(cfg.data.test_subsets)
    if name == "adaptation":
        assert cfg.adapt.batch_size == cfg.adapt.batch[cfg.adapt.control]
        assert cfg.adapt.max_steps == cfg.adapt.steps[cfg.adapt.control]
    if name == "classifier":
        assert cfg.classifier.window > 0 and cfg.classifier.steps > 0


@functools.cache
def pretraining_module(kind: str, profile: str):
    """pretrain@<variant>'s Lightning module (untrained), built from the composed config as the stage builds it."""
    cfg = compose_cfg("config", f"profile={profile}", f"model={kind}")
    kwargs = module_kwargs_fn()(cfg)
    return cfg, kwargs, training_module(kind)(**kwargs)


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("kind", MODEL_KINDS)
def test_every_model_kind_builds_at_its_configured_size(kind, profile):
    cfg, kwargs, module = pretraining_module(kind, profile)
    net = module.model
    assert type(net) is model_kind(kind).network
    assert model_config(kwargs["model"]).d_model == cfg.model.d_model  # the profile's size reaches the network
    assert n_params(net) > 0 and n_params(module.ema.model) == n_params(net)
    if model_kind(kind).baseline:  # own windows: history + future states
        assert module.window_states == cfg.model.history + cfg.model.future
    else:
        assert module.window_states == net.horizon == cfg.data.horizon
        assert (normalizer_of(net) is not None) == bool(cfg.train.normalize)


@pytest.mark.parametrize("profile", PROFILES)
def test_eight_frame_variant_builds(profile):
    """pretrain@incontext_8f: the same model with data.horizon=8."""
    cfg = compose_cfg("config", f"profile={profile}", "model=incontext", "data.horizon=8")
    net = build_network(module_kwargs_fn()(cfg)["model"])
    assert net.horizon == 8


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("control", ("action", "target"))
def test_adaptors_build_over_the_configured_base(control, profile):
    from primal.models.adapt import ADAPTORS, build_adaptor

    cfg = compose_cfg("adaptation", f"profile={profile}", f"adapt.control={control}")
    assert cfg.adapt.method in ADAPTORS and cfg.adapt.variant == f"{cfg.adapt.method}_{control}"
    for method in ADAPTORS:  # each over a fresh base: the finetuning baseline trains its base in place
        base = build_network(module_kwargs_fn()(cfg)["model"])
        adaptor = build_adaptor(base, method, control, num_actions=len(ACTION_LABELS))
        trainable = sum(p.numel() for p in adaptor.parameters() if p.requires_grad)
        assert 0 < trainable <= n_params(adaptor)


@pytest.mark.parametrize("profile", PROFILES)
def test_classifier_builds(profile):
    from primal.eval.action_classifier import ActionClassifier

    c = compose_cfg("classifier", f"profile={profile}").classifier
    clf = ActionClassifier(len(ACTION_LABELS), window=c.window, d_model=c.d_model, depth=c.depth, heads=c.heads,
                           ff=c.ff, dropout=c.dropout)
    assert len(clf.encoder.layers) == c.depth


@pytest.mark.parametrize("profile", PROFILES)
def test_protocol_settings_build(profile):
    from primal.rollout.impulses import load_impulses

    cfg = compose_cfg("config", f"profile={profile}")
    impulses = load_impulses(ROOT / cfg.eval.impulses.file)
    for protocol in ("realism", "impulses", "cbg", "action", "target"):
        s = protocol_settings(cfg, protocol)
        assert s.to_dict()["protocol"] == protocol and s.chunk >= 2
        if protocol != "action":
            assert set(s.subsets) <= set(cfg.data.test_subsets), (protocol, s.subsets)
    assert set(protocol_settings(cfg, "impulses").impulse_names) <= set(impulses)


@pytest.mark.parametrize("name", CLI_CONFIGS)
def test_cli_config_composes(name):
    """`primal generate` / `primal demo` compose their own primary config (no profile group)."""
    from primal.cli import compose as cli_compose

    cfg = compose_cfg(name)
    assert OmegaConf.to_container(cfg) == cli_compose([], CONF, name)  # the CLI's own compose, same result
    assert cfg.postprocess == {"reproject": True, "snap": True, "inertialize": True}  # SPEC §5: all on by default
    assert set(PAPER_IMPULSES) <= set(cfg.control.impulses)
    if name == "generate":
        assert cfg.num_steps == 50  # SPEC §4/§8: K = 50 steps per segment
        assert cfg.num_frames == 240  # paper §5.1.1: 240 frames, 8 s
    # SPEC §6: w_m = 50, w_f = 25 (m/frame units)
    assert (cfg.goal.w_move, cfg.goal.w_facing) == (50.0, 25.0)


# --- the paper profile holds the paper's numbers -----------------------------------------------
@pytest.fixture(scope="module")
def paper() -> DictConfig:
    return compose_cfg("config", "profile=paper")


def test_paper_model_sizes():
    # SPEC §3: InContext: 10 pre-LN encoder layers, d 256, 8 heads, feed-forward 2048, dropout 0.1,
    # "About 13.49 M parameters"; AdaLN (DiT-style ablation, paper §5.1: "denoted as AdaLN"):
    # "About 17.56 M parameters"
    expected = {"incontext": 13.49e6, "adaln": 17.56e6}
    for kind, n in expected.items():
        cfg, _, module = pretraining_module(kind, "paper")
        m, net = cfg.model, module.model
        assert (m.d_model, m.depth, m.heads, m.ff, m.dropout) == (256, 10, 8, 2048, 0.1), kind
        assert abs(n_params(net) - n) < 0.005e6, (kind, n_params(net))
        assert net.dim_state == 267  # SPEC §1: the 267-d state
    # SPEC §9 + paper §2, Related Work (DiP "is conditioned on the motion history of 20 frames ... and generates
    # a 40-frame motion in the future"): DiP-style M = 20, N = 40, 10 diffusion steps
    dip = compose_cfg("config", "profile=paper", "model=dip").model
    assert (dip.history, dip.future, dip.num_timesteps) == (20, 40, 10)
    # SPEC §9: DART-style primitives of history 2 + future 8 frames, a 10-step latent diffusion
    dart = compose_cfg("config", "profile=paper", "model=dart").model
    assert (dart.history, dart.future, dart.num_timesteps) == (2, 8, 10)


def test_paper_representation_and_diffusion(paper):
    d = paper.data
    # paper §1 ("0.5 sec, or 15 frames at 30fps"), §3.2 ("Each motion segment spans 0.5 seconds"), SPEC §1:
    # N = 15 states at 30 fps;
    # paper §5.1.2: InContext-8f "has an 8-frame time horizon" (data.horizon=8, test above)
    assert (d.horizon, d.fps) == (15, 30.0)
    assert d.vel_unit == "m/frame" and paper.train.normalize is False  # SPEC §1 defaults: m/frame, no normalisation
    assert d.shape_noise == 1.0  # SPEC §2: N(0, 1) noise on the betas (default)
    assert paper.body.num_betas == 16  # SPEC §1: 16 betas
    # SPEC §2: training and test subsets of AMASS
    assert list(d.train_subsets) == ["ACCAD", "BMLmovi", "BMLrub", "CMU", "DFaust", "Eyes_Japan_Dataset", "HDM05",
                                     "PosePrior", "SOMA", "MoSh", "SSM"]
    assert sorted(d.test_subsets) == ["HumanEva", "SFU"]
    # SPEC §4: DDPM T = 50, cosine ("squaredcos_cap_v2") schedule; all 50 steps (K) for evaluation
    assert (paper.diffusion.num_timesteps, paper.diffusion.beta_schedule) == (50, "squaredcos_cap_v2")
    assert paper.sampler.num_steps == paper.eval.num_steps == 50
    assert paper.sampler.spacing == "trailing"  # SPEC §4: trailing/linspace, never the release's leading


def test_paper_training(paper):
    t = paper.train
    # SPEC §4: AdamW lr 1e-4 (0.9/0.999, wd 0.01), no schedule, batch 256, EMA 0.999 after 5 %, ~1 M steps,
    # L = L_simple + 1 L_FK + 1 L_FKV
    assert (t.lr, t.lr_schedule, list(t.adam_betas), t.weight_decay) == (1e-4, "constant", [0.9, 0.999], 0.01)
    assert (t.batch_size, t.max_steps, t.ema_decay, t.ema_start_frac) == (256, 1_000_000, 0.999, 0.05)
    assert (t.loss.fk, t.loss.fkv) == (1.0, 1.0)
    assert t.self_seed.prob == 0.0  # SPEC §4-5: ground-truth windows only (teacher forcing), no self-seeding
    kw = module_kwargs_fn()(paper)["train"]
    assert (kw["lr"], kw["max_steps"], kw["num_timesteps"]) == (1e-4, 1_000_000, 50)


def test_paper_evaluation_protocols(paper):
    realism, impulses, cbg = (protocol_settings(paper, p) for p in ("realism", "impulses", "cbg"))
    # paper §5.1.1: "We draw 80 and 160 initial states from the HumanEva and SFU subsets", "replace the
    # ground truth shapes with random samples from N(0, I)", "a 240-frame motion, ie. 8s"; SPEC §8: seed 0, EMA,
    # 50 steps, all post-processing on
    assert realism.subsets == {"HumanEva": 80, "SFU": 160} and realism.num_frames == 240
    assert (realism.betas_std, realism.num_betas, realism.seed) == (1.0, 16, 0)
    assert paper.eval.ema is True and OmegaConf.to_container(paper.eval.rollout_overrides) == {}
    # paper §5.1.2: "We draw 45 random initial states from SFU", "a 3-second motion for each starting state,
    # leading to 225 sequences per method" (45 x 5 impulses); SPEC §6: the five impulses
    assert impulses.subsets == {"SFU": 45} and impulses.num_frames == 90
    assert impulses.impulse_names == list(PAPER_IMPULSES)
    assert sum(impulses.subsets.values()) * len(impulses.impulse_names) == 225
    # SPEC §8: CBG directions {0, 90, 180, 270} deg x speeds {1, 4} m/s, 90 frames, errors from frame 30 on;
    # SPEC §6: w_m = 50, w_f = 25
    assert (cbg.directions_deg, cbg.speeds, cbg.num_frames) == ([0, 90, 180, 270], [1.0, 4.0], 90)
    assert paper.eval.metrics.control_start_frame == 30
    assert (cbg.w_move, cbg.w_facing) == (50.0, 25.0)
    # SPEC §8: Tab. 3 action: 90 frames, gamma 1; target reaching: distances {1.0, 1.5} m, 60 frames
    action, target = protocol_settings(paper, "action"), protocol_settings(paper, "target")
    assert (action.num_frames, action.gamma) == (90, 1.0)
    assert (target.distances, target.num_frames) == ([1.0, 1.5], 60)


def test_paper_metrics(paper):
    m = paper.eval.metrics
    # paper §5.1.1 ASR: both feet "within a tolerance of 5cm" and "horizontal velocities are both above
    # 15cm/s"; SPEC §8: feet = joints 10 and 11, Y-up
    assert (list(m.foot_joints), m.up_axis, m.contact_height, m.skate_speed) == ([10, 11], 1, 0.05, 0.15)
    # paper §5.1.1 ANCR: a collision when "the lowest body joint is deeper than 5cm below the ground plane"
    assert m.penetration_height == -0.05
    assert m.fps == 30.0
    assert paper.eval.ard.report_scale == 1000.0  # paper Tab. 1/2: ARD x 1e-3


def test_paper_impulses(paper):
    from primal.rollout.impulses import load_impulses

    impulses = load_impulses(ROOT / paper.eval.impulses.file)  # SPEC §6, m/frame
    for name, terms in PAPER_IMPULSES.items():
        got = [(tuple(t.joints), tuple(t.per_frame())) for t in impulses[name].terms]
        assert got == [(j, v) for j, v in terms], name


def test_paper_study_and_adaptation():
    cfg = compose_cfg("adaptation", "profile=paper")
    # paper §5.1.1: "For each method we render 50 videos"; §5.1.2: "we render 30 videos per action";
    # realism pairs are as long as Tab. 1's rollouts (null: eval.realism.num_frames = 240)
    assert cfg.study.realism.pairs_per_baseline == 50 and cfg.study.realism.num_frames is None
    assert cfg.study.impulses.pairs_per_impulse == 30
    # SPEC §7: lr 1e-4; action batch 16, target batch 256; CFG gamma 1 at evaluation
    a = cfg.adapt
    assert (a.lr, a.batch.action, a.batch.target, a.gamma) == (1e-4, 16, 256, 1.0)
    assert cfg.eval.action.gamma == cfg.eval.target.gamma == 1.0
    # SPEC §8: R-precision classifier: "a 4-layer transformer"
    assert compose_cfg("classifier", "profile=paper").classifier.depth == 4


def test_cpu_profile_keeps_the_papers_k():
    """README: "Every rollout uses the paper's K = 50" (the cpu profile, which `dvc repro` runs)."""
    cfg = compose_cfg("config", "profile=cpu")
    assert cfg.sampler.num_steps == cfg.eval.num_steps == 50
    assert cfg.diffusion.num_timesteps == 50
