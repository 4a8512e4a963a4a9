"""The demo's adaptor controls: an action selector with the CFG scale, a target clicked on the floor."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from adapt_fakes import write_base_checkpoint
from primal.demo.adaptor_controls import ActionControls, TargetControls, floor_point
from primal.demo.extensions import load_extension
from primal.models.adapt.checkpoint import load_base, save_adaptor
from primal.models.adapt.conditioners import target_in_frame
from primal.models.adapt.factory import build_adaptor
from primal.models.adapt.guided import GuidedAdaptor
from primal.motion import canonical as cn
from primal.rollout.factory import load_generator

LABELS = ["jump", "kick", "punch", "run", "walk"]


class Notes:
    def __init__(self):
        self.events = []

    def note(self, kind, value=None):
        self.events.append((kind, value))


class Page:
    world_offset = np.array([-1.0, 0.0, -2.0])  # the follow camera shifted the world by (-1, -2)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("adaptors")
    base = write_base_checkpoint(tmp / "base.ckpt")
    files = {}
    for control in ("action", "target"):
        net, _ = load_base(base)
        save_adaptor(tmp / f"{control}.pt", build_adaptor(net, "controlnet", control, len(LABELS)), base,
                     labels=LABELS if control == "action" else [], config={"gamma": 1.5})
        files[control] = tmp / f"{control}.pt"
    return load_generator(str(base), num_steps=2), files, tmp


def frame(b=1):
    return cn.canonical_frame(torch.randn(b, 22, 3, generator=torch.Generator().manual_seed(0)))


def test_floor_point_of_a_click_ray():
    np.testing.assert_allclose(floor_point((0.0, 2.0, -3.0), (0.0, -2.0, 3.0)), [0.0, 0.0, 0.0], atol=1e-12)
    assert floor_point((0.0, 2.0, 0.0), (0.0, 0.5, 1.0)) is None  # looking up: no floor


def test_action_selector_and_cfg_scale_condition_the_next_segments(setup):
    rollout, files, _ = setup
    controls = load_extension("action", rollout, {"checkpoint": str(files["action"])})
    assert isinstance(controls, ActionControls) and controls.labels == LABELS and controls.gamma == 1.5
    notes = Notes()
    controls.set_action("punch", notes)
    model = controls.conditioner(rollout.model, frame(), 3)
    assert isinstance(model, GuidedAdaptor) and int(model.y) == LABELS.index("punch") and model.gamma == 1.5
    assert notes.events == [("action", "punch")]
    with pytest.raises(ValueError, match="unknown action 'wave'"):
        ActionControls(rollout, {"checkpoint": str(files["action"]), "action": "wave"})
    with pytest.raises(ValueError, match="a target adaptor, not a action one"):
        ActionControls(rollout, {"checkpoint": str(files["target"])})


def test_a_click_on_the_floor_sets_the_world_target(setup):
    rollout, files, _ = setup
    controls = TargetControls(rollout, {"checkpoint": str(files["target"])})
    assert controls.conditioner(rollout.model, frame(), 0) is rollout.model  # no target: the base model
    controls.page = Page()
    notes = Notes()
    xz = controls.click((0.0, 2.0, -3.0), (0.0, -2.0, 3.0), notes)  # hits scene (0, 0, 0) = world (1, 2)
    np.testing.assert_allclose(xz, [1.0, 2.0])
    assert notes.events == [("target", [1.0, 2.0])]
    f = frame()
    model = controls.conditioner(rollout.model, f, 1)
    torch.testing.assert_close(model.y, target_in_frame(torch.tensor([1.0, 2.0]), f))


def test_rollout_runs_under_the_adaptor_controls(setup):
    rollout, files, _ = setup
    controls = TargetControls(rollout, {"checkpoint": str(files["target"]), "target": [2.0, 3.0]})
    n = rollout.required_frames
    transl = torch.zeros(1, n, 3)
    transl[..., 1] = 0.9
    rot = torch.eye(3).expand(1, n, 22, 3, 3).clone()
    segs = list(rollout.segments(transl, rot, torch.zeros(1, 16), 3 * rollout.frames_per_segment,
                                 generator=torch.Generator().manual_seed(0), conditioner=controls.conditioner))
    assert len(segs) == 3 and all(torch.isfinite(s.joints).all() for s in segs)


def test_an_adaptor_over_another_base_is_refused(setup, tmp_path):
    rollout, files, _ = setup
    other = load_generator(str(write_base_checkpoint(tmp_path / "other.ckpt", seed=1)), num_steps=2)
    with pytest.raises(ValueError, match="sha256"):
        ActionControls(other, {"checkpoint": str(files["action"])})


def test_primal_demo_builds_with_an_adaptor_file(setup, tmp_path):
    """`primal demo checkpoint=... init.file=... adaptor=<adaptor.pt>`: the session carries its controls."""
    from primal.body.models import MannequinBody
    from primal.demo.cli import build, compose
    from primal.io.export import write_amass_npz

    rollout, files, tmp = setup
    clip = write_amass_npz(tmp_path / "clip.npz", torch.zeros(20, 3) + torch.tensor([0.0, 0.9, 0.0]),
                           torch.zeros(20, 22, 3), torch.zeros(16), MannequinBody())
    cfg = compose([f"checkpoint={tmp / 'base.ckpt'}", f"init.file={clip}", f"adaptor={files['action']}",
                   "adaptor_cfg.action=kick", "port=18731", "num_steps=2"])
    session = build(cfg)
    try:
        (controls,) = session.extensions
        assert isinstance(controls, ActionControls) and controls.labels[controls.label] == "kick"
        assert session.meta["init_source"] == f"{clip} frames 0-{rollout.required_frames - 1}"
        free = OmegaConf.load(Path(__file__).parents[1] / "conf" / "sampler" / "free_motion.yaml")  # the motor model's
        assert {k: session.meta[k] for k in free} == dict(free) == {k: getattr(session.producer.rollout.sampler, k) for k in free}
    finally:
        session.stop()


def test_the_demo_adaptor_runs_on_the_demos_runtime(setup, tmp_path):
    """`primal demo runtime=onnx adaptor=<adaptor.pt>`: the adaptor's graphs run with the base's."""
    pytest.importorskip("onnxruntime")
    from primal.models.onnx_runtime import OnnxAdaptor

    _, files, tmp = setup
    rollout = load_generator(str(tmp / "base.ckpt"), num_steps=2, runtime="onnx")
    controls = TargetControls(rollout, {"checkpoint": str(files["target"]), "target": [2.0, 3.0]})
    assert isinstance(controls.adaptor, OnnxAdaptor)
    model = controls.conditioner(rollout.model, frame(), 0)
    assert isinstance(model, GuidedAdaptor) and model.adaptor is controls.adaptor
    n = rollout.required_frames
    transl = torch.zeros(1, n, 3)
    transl[..., 1] = 0.9
    rot = torch.eye(3).expand(1, n, 22, 3, 3).clone()
    (seg,) = rollout.segments(transl, rot, torch.zeros(1, 16), rollout.frames_per_segment,
                              generator=torch.Generator().manual_seed(0), conditioner=controls.conditioner)
    assert torch.isfinite(seg.joints).all()
