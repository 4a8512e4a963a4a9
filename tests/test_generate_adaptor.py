"""`primal generate adaptor=...`: an action schedule and a world target drive an adapted model."""
from __future__ import annotations

import json

import pytest
import torch

from adapt_fakes import write_base_checkpoint
from primal import cli
from primal.body.models import MannequinBody
from primal.io.export import write_amass_npz
from primal.models.adapt.checkpoint import load_base, save_adaptor
from primal.models.adapt.conditioners import ActionConditioner, TargetConditioner, adaptor_conditioner
from primal.models.adapt.factory import build_adaptor

LABELS = ["jump", "kick", "punch", "run", "walk"]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gen_adaptor")
    base = write_base_checkpoint(tmp / "base.ckpt")
    out = {"base": base, "tmp": tmp}
    for control in ("action", "target"):
        net, _ = load_base(base)
        save_adaptor(tmp / f"{control}.pt", build_adaptor(net, "controlnet", control, len(LABELS)), base,
                     labels=LABELS if control == "action" else [])
        out[control] = tmp / f"{control}.pt"
    out["clip"] = write_amass_npz(tmp / "clip.npz", torch.zeros(20, 3) + torch.tensor([0.0, 0.9, 0.0]),
                                  torch.zeros(20, 22, 3), torch.zeros(16), MannequinBody())
    return out


def generate(files, name, *overrides):
    cfg = cli.compose([f"checkpoint={files['base']}", f"init.file={files['clip']}", "num_frames=40", "num_steps=2",
                       "progress=false", "print_segments=false", f"out={files['tmp'] / name}.npz", *overrides])
    return cli.generate(cfg)


def test_an_action_schedule_and_a_target_drive_the_adapted_model(files):
    out = generate(files, "sched", f"adaptor={files['action']}",
                   "action=[{frame: 0, action: walk}, {frame: 28, action: punch}]", "cfg_scale=1.5")
    assert out.joints.shape == (1, 40, 22, 3) and torch.isfinite(out.joints).all()
    report = json.loads(out.report.read_text())
    assert report["config"]["adaptor"] == str(files["action"]) and report["config"]["cfg_scale"] == 1.5
    out = generate(files, "target", f"adaptor={files['target']}", "target=[2.0, 3.0]")
    assert torch.isfinite(out.joints).all()


def test_the_conditioner_follows_the_adaptor_kind():
    payload = {"control": "action", "labels": LABELS, "config": {"gamma": 2.0}}
    cond = adaptor_conditioner(object(), payload, action=[{"frame": 0, "action": "run"}])
    assert isinstance(cond, ActionConditioner) and cond.gamma == 2.0 and cond.label_at(100) == LABELS.index("run")
    assert adaptor_conditioner(object(), payload).label_at(0) == 0  # default: the first label
    target = adaptor_conditioner(object(), {"control": "target", "config": {}}, target=[1.0, 2.0], gamma=0.5)
    assert isinstance(target, TargetConditioner) and target.gamma == 0.5
    with pytest.raises(ValueError, match="needs target"):
        adaptor_conditioner(object(), {"control": "target", "config": {}})
    with pytest.raises(ValueError, match="not target"):
        adaptor_conditioner(object(), payload, target=[1.0, 2.0])


def test_adaptor_errors_are_one_line(files, tmp_path, capsys):
    args = [f"checkpoint={files['base']}", f"init.file={files['clip']}", "num_frames=20", f"out={tmp_path}/x.npz"]
    assert cli.main(["generate", *args, "action=kick"]) == 2
    assert "action= needs adaptor=<adaptor.pt>" in capsys.readouterr().err
    assert cli.main(["generate", *args, f"adaptor={files['action']}", "action=wave"]) == 2
    assert "unknown action 'wave'" in capsys.readouterr().err
    other = write_base_checkpoint(tmp_path / "other.ckpt", seed=1)
    assert cli.main(["generate", *args[1:], f"checkpoint={other}", f"adaptor={files['action']}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sha256" in err[0] and not list(tmp_path.glob("x*"))


def test_an_adapted_model_on_the_onnx_runtime_follows_torch(files):
    """`primal generate adaptor=... runtime=onnx`: the base and its adaptor as graphs, cached beside the
    adaptor, under classifier-free guidance, within 1 mm of the torch rollout."""
    pytest.importorskip("onnxruntime")
    args = (f"adaptor={files['target']}", "target=[2.0, 3.0]", "cfg_scale=1.5")
    ref = generate(files, "target_torch", *args)
    got = generate(files, "target_onnx", *args, "runtime=onnx")
    assert float((got.joints - ref.joints).norm(dim=-1).max()) < 1e-3
    graphs = sorted(p.name.split(".")[0] for p in (files["tmp"] / ".onnx" / "target").glob("*.onnx"))
    assert graphs == ["base", "controlled"]
    assert json.loads(got.report.read_text())["config"]["runtime"] == "onnx"
