"""The adaptation protocols (docs/adaptation.md#evaluation): targets, their errors, the per-sequence
controls reaching the adaptor, and the action / target runs with their rows."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from adapt_fakes import write_base_checkpoint
from fakes import write_fake_store
from primal.data.store import MotionStore
from primal.eval.action_classifier import ActionClassifier
from primal.eval.metrics import MetricConfig
from primal.eval.protocols import (GROUND_TRUTH, ProtocolSettings, load_adapted_models, protocol_settings, run_action,
                                   run_target, select_initial_states, target_goals)
from primal.eval.protocols.scoring import target_errors
from primal.models.adapt.checkpoint import load_base, save_adaptor
from primal.models.adapt.conditioners import LabelConditioner, TargetConditioner, row_conditioner
from primal.models.adapt.factory import build_adaptor

LABELS = ["jump", "kick", "punch", "run", "walk"]


def test_target_errors_are_the_closest_approach():
    t = torch.linspace(0, 2, 21, dtype=torch.float64)
    joints = torch.zeros(1, 21, 22, 3, dtype=torch.float64)
    joints[0, :, 0, 2] = t                                   # the pelvis walks 2 m along +z
    near, far = np.array([[0.0, 1.0]]), np.array([[1.0, 1.0]])
    cfg = MetricConfig()
    e = target_errors(joints, near, cfg, radius=0.3)
    assert e["target_error"][0] == pytest.approx(0.0, abs=1e-9) and e["reached"][0] == 1.0
    assert e["final_distance"][0] == pytest.approx(1.0)
    e = target_errors(joints, far, cfg, radius=0.3)
    assert e["target_error"][0] == pytest.approx(1.0) and e["reached"][0] == 0.0


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("adapt_protocols")
    base = write_base_checkpoint(tmp / "base.ckpt")
    store = write_fake_store(tmp / "store", sequences=3, frames=40)
    for control in ("action", "target"):
        for method in ("controlnet", "finetune"):
            net, _ = load_base(base)
            adaptor = build_adaptor(net, method, control, len(LABELS))
            if method == "controlnet":  # leave the zero init: its branch now changes the output, per control
                torch.manual_seed(1)
                for k, p in adaptor.named_parameters():
                    if k.startswith(("zero.", "control.")):
                        p.data.normal_(0, 0.5)
            path = tmp / "adapt" / f"{method}_{control}" / "adaptor.pt"
            path.parent.mkdir(parents=True)
            save_adaptor(path, adaptor, base, labels=LABELS if control == "action" else [])
    states = select_initial_states(MotionStore(store / "test"), {"SFU": 2}, 20, 0, "first")
    return {"tmp": tmp, "base": base, "states": states}


def settings(protocol: str, **kw) -> ProtocolSettings:
    return protocol_settings(protocol, subsets={"SFU": 2}, num_frames=20, batch_size=64, **kw)


def test_target_goals_are_relative_to_the_initial_facing(setup):
    states = setup["states"]
    g = target_goals(states, [0.0, 90.0], [1.5])
    start = states.joints[:, 0, 0][:, [0, 2]]
    n = len(states)
    np.testing.assert_allclose(np.linalg.norm(g["target"] - np.concatenate([start, start]), axis=1), 1.5, rtol=1e-6)
    ahead, left = g["offset"][:n], g["offset"][n:]
    np.testing.assert_allclose((ahead * left).sum(1), 0.0, atol=1e-6)             # 90 deg apart
    np.testing.assert_allclose(ahead[:, 0] * left[:, 1] - ahead[:, 1] * left[:, 0], -1.5 ** 2, rtol=1e-6)  # left of +z is +x


def test_row_conditioner_binds_one_control_per_sequence():
    assert isinstance(row_conditioner(object(), "action")(torch.tensor([0, 3])), LabelConditioner)
    assert isinstance(row_conditioner(object(), "target", 2.0)(torch.zeros(2, 2)), TargetConditioner)
    with pytest.raises(ValueError, match="unknown control"):
        row_conditioner(object(), "dance")
    with pytest.raises(ValueError, match="one index per sequence"):
        LabelConditioner(object(), torch.zeros(2, 2, dtype=torch.long))


def test_action_protocol_asks_every_label_and_scores_r_precision(setup):
    states = setup["states"]
    states = dataclasses.replace(states, subsets=["kick", "walk"][:len(states)])
    models, skipped, labels = load_adapted_models(["controlnet", "finetune", "omnicontrolnet"], "action",
                                                  setup["tmp"] / "adapt", setup["base"], num_steps=2)
    assert [m.name for m in models] == ["controlnet", "finetune", "base"] and labels == LABELS
    assert "omnicontrolnet" in skipped and "not found" in skipped["omnicontrolnet"]
    torch.manual_seed(0)
    clf = ActionClassifier(len(LABELS), window=10, d_model=16, depth=1, heads=2, ff=32).eval()
    res = run_action(models, states, settings("action"), MetricConfig(), clf, labels, skipped=skipped)
    m = res.metrics
    n = len(states)
    for name in ("controlnet", "finetune", "base"):
        s = m["models"][name]
        assert s["num_sequences"] == n * len(LABELS) and set(s["by_action"]) == set(LABELS)
        assert 0.0 <= s["r_precision"] <= 1.0 and s["asr"] is not None
    assert m["ground_truth"]["num_sequences"] == n and m["ground_truth"]["r_precision"] is not None
    rows = [r for r in res.per_sequence if r["row"] == "controlnet"]
    assert [r["action"] for r in rows] == [a for a in LABELS for _ in range(n)]
    # the (zero-init) finetuning adaptor is exactly the base model; the perturbed ControlNet is not, per label
    gen = {name: np.array([[r["asr"], r["ard"] if r["ard"] is not None else 0.0] for r in res.per_sequence
                           if r["row"] == name]) for name in ("controlnet", "finetune", "base")}
    np.testing.assert_array_equal(gen["finetune"], gen["base"])
    assert m["models"]["controlnet"]["ancr"] is not None
    gt = [r for r in res.per_sequence if r["row"] == GROUND_TRUTH]
    assert [r["action"] for r in gt] == list(states.subsets)


def test_target_protocol_rows_and_the_control_reaching_the_adaptor(setup):
    models, skipped, _ = load_adapted_models(["controlnet", "finetune"], "target", setup["tmp"] / "adapt",
                                             setup["base"], num_steps=2)
    res = run_target(models, setup["states"], settings("target", directions_deg=[0.0, 180.0], distances=[1.0]),
                     MetricConfig())
    m = res.metrics
    n = len(setup["states"])
    for name in ("controlnet", "finetune", "base"):
        s = m["models"][name]
        assert s["num_sequences"] == 2 * n and set(s["by_distance"]) == {"1"} and set(s["by_direction"]) == {"0", "180"}
        assert s["target_error"] >= 0 and 0 <= s["reached"] <= 1
    assert m["ground_truth"]["target_error"] is None and "no target" in m["ground_truth"]["note"]
    err = {name: [r["target_error"] for r in res.per_sequence if r["row"] == name] for name in ("controlnet", "finetune",
                                                                                              "base")}
    assert err["finetune"] == err["base"]           # zero-init finetuning: the base model exactly
    assert err["controlnet"] != err["base"]         # a trained-looking branch: the target reaches it
    assert m["conditions"]["relative_to"] == "initial facing" and m["settings"]["success_radius"] == 0.3
