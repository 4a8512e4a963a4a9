"""Evaluation protocols (docs/evaluation.md): initial states, batching, counts and keys of the metric files.

Fast tests drive the protocols in-process with a fake generator (any history length, like the
DiP/DART-style baselines); the slow test trains a tiny smoke checkpoint and runs
`pipelines/evaluate.py` for each protocol and `pipelines/tables.py` on the result.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import torch

from fakes import run_pipeline, write_fake_store
from primal.body.models import MannequinBody
from primal.data.store import MotionStore
from primal.eval.metrics import MetricConfig, PoseManifold
from primal.eval.protocols import (EvalModel, ProtocolSettings, build_pose_distance, cbg_goals, initial_facing,
                                   protocol_settings, run_protocol, select_initial_states)
from primal.rollout.generator import RolloutError
from primal.rollout.guidance import GuidanceTarget
from primal.rollout.impulses import Impulse, load_impulses

ROOT = Path(__file__).resolve().parents[1]
REALISM_KEYS = {"asr", "asr_gmd", "ancr", "ard", "num_sequences"}


class StandStill:
    """A generator that holds the last initial frame (standing still) and records its calls."""

    def __init__(self, body, required_frames: int) -> None:
        self.body, self.required_frames = body, required_frames
        self.cfg = SimpleNamespace(num_steps=3)
        self.calls: list[dict] = []

    def generate(self, init_transl, init_rotmats, betas, num_frames, generator=None, impulse=None,
                 guidance_schedule=None):
        b = init_transl.shape[0]
        self.calls.append({"transl": tuple(init_transl.shape), "rot": tuple(init_rotmats.shape),
                           "betas": betas.clone(), "impulse": impulse, "guidance": guidance_schedule})
        rot = init_rotmats[:, -1:].expand(b, num_frames, 22, 3, 3)
        transl = init_transl[:, -1:].expand(b, num_frames, 3).clone()
        joints = self.body.joints_from_rotmats(betas[:, None], transl, rot)
        joints[..., 1] -= joints[..., 1].flatten(1).amin(1)[:, None, None]  # feet on the floor
        return SimpleNamespace(joints=joints, rotations=rot, transl=transl)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = write_fake_store(tmp_path_factory.mktemp("store") / "prepared", sequences=3, frames=60)
    return MotionStore(root / "test"), MotionStore(root / "train")


def settings(protocol: str, **kw) -> ProtocolSettings:
    base = {"realism": dict(subsets={"HumanEva": 2, "SFU": 4}, num_frames=30),
            "impulses": dict(subsets={"SFU": 3}, num_frames=20, impulse_names=["left_kick", "flip_back"]),
            "cbg": dict(subsets={"SFU": 2}, num_frames=40, directions_deg=[0, 90, 180, 270], speeds=[1.0, 4.0])}
    return protocol_settings(protocol, batch_size=5, **{**base[protocol], **kw})


def test_each_protocol_has_its_own_settings():
    from dataclasses import replace

    from primal.eval.protocols import SETTINGS, CbgSettings, ImpulsesSettings, RealismSettings, TargetSettings
    from primal.rollout.settings import GuidanceSettings

    shared = {"protocol", "subsets", "num_frames", "chunk_frames", "seed", "batch_size", "betas_std", "num_betas",
              "selection", "gt_floor", "device"}
    own = {"realism": set(), "impulses": {"impulse_names"},
           "cbg": {"directions_deg", "speeds", "facing", "w_move", "w_facing", "horizontal", "guidance_mode", "max_dv",
                   "max_turn_deg", "guidance_final", "unguided_reference"},
           "action": {"gamma"}, "target": {"gamma", "directions_deg", "distances", "success_radius"}}
    for protocol, fields in own.items():
        st = protocol_settings(protocol, subsets={"SFU": 1}, num_frames=40)
        assert type(st) is SETTINGS[protocol] and isinstance(st, ProtocolSettings) and st.protocol == protocol
        assert set(st.to_dict()) == shared | fields, protocol  # only the fields that apply (metrics.json)
        assert set(type(st).own_fields()) == fields
    assert ImpulsesSettings.config_keys() == {"impulse_names": "names"}
    st = settings("cbg", guidance_mode="gradient", w_move=12.5)
    st2 = replace(st, max_dv=2.0)  # attributes and dataclasses.replace as before
    assert isinstance(st2, CbgSettings) and st2.max_dv == 2.0 and st2.w_move == 12.5
    assert st2.guidance == GuidanceSettings(mode="gradient", w_move=12.5, max_dv=2.0)
    assert settings("realism").chunk == 30 and not hasattr(settings("realism"), "speeds")
    with pytest.raises(TypeError, match="CbgSettings"):
        RealismSettings(protocol="cbg", subsets={}, num_frames=30)
    with pytest.raises(TypeError):
        protocol_settings("realism", subsets={}, num_frames=30, speeds=[1.0])  # not a realism field
    with pytest.raises(ValueError, match="unknown protocol"):
        protocol_settings("dance", subsets={}, num_frames=30)
    size = {"subsets": {}, "num_frames": 30}
    assert TargetSettings(**size).directions_deg == CbgSettings(**size).directions_deg


def test_initial_states_are_non_overlapping_chunks_and_counts_are_recorded(store):
    test, _ = store
    s = select_initial_states(test, {"HumanEva": 5, "SFU": 4}, chunk_frames=25, seed=0)
    # 3 SFU sequences of 60 frames -> 2 chunks of 25 each (starts 0, 25); no HumanEva at all
    assert s.counts == {"HumanEva": {"requested": 5, "available": 0, "selected": 0},
                        "SFU": {"requested": 4, "available": 6, "selected": 4}}
    assert len(s) == 4 and s.transl.shape == (4, 25, 3) and s.pose.shape == (4, 25, 22, 3)
    assert set(s.starts) <= {0, 25}
    assert len(set(zip(s.names, s.starts))) == 4
    k = test.meta["names"].index(s.names[0])
    a = int(test.offsets[k]) + s.starts[0]
    np.testing.assert_array_equal(s.joints[0], test.joints[a:a + 25])
    again = select_initial_states(test, {"HumanEva": 5, "SFU": 4}, chunk_frames=25, seed=0)
    assert again.names == s.names and again.starts == s.starts  # seeded
    first = select_initial_states(test, {"SFU": 2}, chunk_frames=25, selection="first")
    assert first.starts == [0, 25] and first.names[0] == first.names[1]
    everything = select_initial_states(test, {"SFU": 100}, chunk_frames=25)
    assert everything.counts["SFU"] == {"requested": 100, "available": 6, "selected": 6}
    with pytest.raises(ValueError, match="no chunk"):
        select_initial_states(test, {"HumanEva": 3}, chunk_frames=25)


def test_pose_manifold_from_training_poses(store):
    _, train = store
    pm = build_pose_distance(train, max_poses=50, seed=0)
    assert isinstance(pm, PoseManifold) and len(pm) == 50 and pm.total_poses == train.num_frames
    d = pm.distance(torch.from_numpy(np.array(train.pose[:10, 1:])), rep="aa")
    assert d.shape == (10,) and (d >= 0).all()


@pytest.mark.parametrize("history", [2, 5])
def test_realism_passes_history_frames_and_counts(store, history):
    test, train = store
    st = settings("realism")
    states = select_initial_states(test, st.subsets, st.chunk, st.seed)
    body = MannequinBody()
    gens = [StandStill(body, history), StandStill(body, history)]
    models = [EvalModel("a", gens[0], "a.ckpt"), EvalModel("b", gens[1], "b.ckpt")]
    res = run_protocol(models, states, st, MetricConfig(), build_pose_distance(train, max_poses=200),
                       skipped={"dip": "missing"})
    m = res.metrics
    assert list(m["models"]) == ["a", "b"] and m["skipped"] == {"dip": "missing"}
    assert m["initial_states"]["subsets"]["SFU"] == {"requested": 4, "available": 6, "selected": 4}
    assert m["initial_states"]["subsets"]["HumanEva"]["selected"] == 0
    for row in (m["models"]["a"], m["ground_truth"]):
        assert REALISM_KEYS <= set(row) and row["num_sequences"] == 4
        assert set(row["by_subset"]) == {"SFU"}
    a = m["models"]["a"]
    assert a["required_frames"] == history and a["num_steps"] == 3 and a["checkpoint"] == "a.ckpt"
    assert a["asr"] == 0.0 and a["ancr"] == 1.0  # standing still on the floor
    # batches of 5 -> one call of 4; the first `history` frames of each chunk; 16 random betas
    assert [c["transl"] for c in gens[0].calls] == [(4, history, 3)]
    assert gens[0].calls[0]["rot"] == (4, history, 22, 3, 3)
    assert torch.equal(gens[0].calls[0]["betas"], gens[1].calls[0]["betas"])  # shared by models
    assert m["metric_config"] == MetricConfig().to_dict()
    assert len(res.per_sequence) == 3 * 4
    assert {"foot_height", "speed"} <= set(res.traces["a"]) and len(res.traces["a"]["speed"]) == 30


def test_chunks_shorter_than_the_rollout_give_a_chunk_long_ground_truth(store):
    test, _ = store
    st = settings("realism", chunk_frames=20)
    states = select_initial_states(test, st.subsets, st.chunk, st.seed)
    res = run_protocol([EvalModel("m", StandStill(MannequinBody(), 2))], states, st, MetricConfig())
    assert res.metrics["ground_truth"]["num_frames"] == 20 and res.metrics["num_frames"] == 30
    assert res.metrics["initial_states"]["subsets"]["SFU"]["available"] == 9  # 3 x 60 // 20
    assert len(res.traces["m"]["speed"]) == 30 and len(res.traces["ground_truth"]["speed"]) == 20
    assert res.metrics["models"]["m"]["ard"] is None  # no pose distance given: ARD not computed


def test_impulses_one_batch_per_impulse(store):
    test, train = store
    st = settings("impulses")
    states = select_initial_states(test, st.subsets, st.chunk, st.seed)
    gen = StandStill(MannequinBody(), 3)
    imps = load_impulses(ROOT / "conf/control/impulses.yaml")
    res = run_protocol([EvalModel("m", gen)], states, st, MetricConfig(), build_pose_distance(train, max_poses=100),
                       impulses=imps)
    m = res.metrics
    assert [c["impulse"].name for c in gen.calls] == ["left_kick", "flip_back"]
    assert all(isinstance(c["impulse"], Impulse) and c["transl"] == (3, 3, 3) for c in gen.calls)
    assert m["impulses"] == ["left_kick", "flip_back"]
    assert m["models"]["m"]["num_sequences"] == 6 and set(m["models"]["m"]["by_impulse"]) == {"left_kick", "flip_back"}
    assert m["ground_truth"]["num_sequences"] == 3
    with pytest.raises(ValueError, match="unknown impulses"):
        run_protocol([EvalModel("m", gen)], states, settings("impulses", impulse_names=["nope"]), MetricConfig(),
                     impulses=imps)


def test_cbg_goals_relative_to_initial_facing_and_errors(store):
    test, train = store
    st = settings("cbg")
    states = select_initial_states(test, st.subsets, st.chunk, st.seed)
    goals = cbg_goals(states, st.directions_deg, st.speeds)
    assert len(goals["state"]) == 2 * 4 * 2
    face = initial_facing(states)
    i0 = (goals["direction_deg"] == 0) & (goals["speed"] == 1.0)
    np.testing.assert_allclose(goals["direction"][i0], face, atol=1e-9)
    i90 = goals["direction_deg"] == 90  # the body's left: up x forward
    left = np.stack([face[:, 1], -face[:, 0]], -1)  # (x, z) of Y x (fx, 0, fz) = (fz, 0, -fx)
    np.testing.assert_allclose(goals["direction"][i90][:2], left, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(goals["velocity"], axis=1), goals["speed"])

    gen = StandStill(MannequinBody(), 2)
    res = run_protocol([EvalModel("m", gen)], states, st, MetricConfig(), build_pose_distance(train, max_poses=100))
    m = res.metrics
    # 16 guided sequences in batches of 5 (guidance targets per batch), then 2 unguided
    assert [c["transl"][0] for c in gen.calls] == [5, 5, 5, 1, 2]
    g = gen.calls[0]["guidance"]
    assert isinstance(g, GuidanceTarget) and g.velocity.shape == (5, 3) and g.facing.shape == (5, 3)
    assert gen.calls[-1]["guidance"] is None
    s = m["models"]["m"]
    assert s["num_sequences"] == 16 and set(s["by_speed"]) == {"1", "4"} and set(s["by_direction"]) == {"0", "90", "180", "270"}
    # standing still: the velocity error is the goal speed, the facing error the goal angle
    assert s["by_speed"]["1"]["velocity_error"] == pytest.approx(1.0, abs=1e-6)
    assert s["by_speed"]["4"]["velocity_error"] == pytest.approx(4.0, abs=1e-6)
    # (the fake holds frame 1; the fake data turn by 1 rad/s, so its facing is ~2 deg off frame 0's)
    assert s["by_direction"]["0"]["facing_error_deg"] == pytest.approx(0.0, abs=3.0)
    assert s["by_direction"]["90"]["facing_error_deg"] == pytest.approx(90.0, abs=3.0)
    assert s["by_direction"]["180"]["facing_error_deg"] == pytest.approx(180.0, abs=3.0)
    assert m["unguided"]["m"]["velocity_error"] == pytest.approx(2.5, abs=1e-6)
    assert m["ground_truth"]["velocity_error"] is None and m["ground_truth"]["num_sequences"] == 2
    assert m["conditions"]["start_frame"] == 30
    class NoGuidance(StandStill):
        def generate(self, *args, guidance_schedule=None, **kw):
            if guidance_schedule is not None:
                raise NotImplementedError("no CBG here")
            return super().generate(*args, **kw)

    class Runaway(StandStill):
        def generate(self, *args, guidance_schedule=None, **kw):
            if guidance_schedule is not None:
                raise RolloutError("motion diverged in sequence 0 at segment 3")
            return super().generate(*args, **kw)

    res = run_protocol([EvalModel("m", gen), EvalModel("latent", NoGuidance(MannequinBody(), 3)),
                        EvalModel("wild", Runaway(MannequinBody(), 3))], states, st, MetricConfig())
    assert list(res.metrics["models"]) == ["m"] and res.metrics["unsupported"] == {"latent": "no CBG here"}
    # a guided rollout that runs away is reported (with the rollout's error), not fatal to the protocol
    assert res.metrics["diverged"] == {"wild": "motion diverged in sequence 0 at segment 3"}
    assert "wild" in res.metrics["unguided"]
    with pytest.raises(ValueError, match="control_start_frame"):
        run_protocol([EvalModel("m", gen)], states, settings("cbg", num_frames=31, chunk_frames=40), MetricConfig())


# ----------------------------------------------------------------------------------------------
# end to end: smoke checkpoint -> evaluate@{realism, impulses, cbg} -> tables
# ----------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_smoke_protocols_write_metric_files_and_tables(tmp_path):
    write_fake_store(tmp_path / "prepared", sequences=3, frames=60)
    (tmp_path / "reports").mkdir()
    (tmp_path / "reports" / "data_report.json").write_text(json.dumps({"data": "embedded synthetic (not AMASS)"}))
    common = ["profile=smoke", f"data.store_dir={tmp_path}/prepared", f"data.report_dir={tmp_path}/reports",
              f"tracking.uri=sqlite:///{tmp_path}/mlflow.db"]
    run_pipeline("pretrain.py", *common, "train.max_steps=4", "train.ckpt_every=2",
                 f"train.ckpt_dir={tmp_path}/ckpt", f"train.out_dir={tmp_path}/models/incontext_15f",
          f"train.report_dir={tmp_path}/pretrain", f"hydra.run.dir={tmp_path}/hydra/pretrain")
    shutil.copytree(tmp_path / "models/incontext_15f", tmp_path / "models/adaln_15f")  # a second model
    ev = [*common, f"eval.model_dir={tmp_path}/models", f"eval.out_dir={tmp_path}/eval",
          "eval.models=[incontext_15f,adaln_15f,dip]"]
    expected = {"realism": 2, "impulses": 2 * 2, "cbg": 1 * 2}  # smoke: states x conditions per model
    # the DVC stages run one protocol each; by hand a list runs them in one process
    run_pipeline("evaluate.py", *ev, "eval.protocol=[realism,impulses,cbg]",
          f"hydra.run.dir={tmp_path}/hydra/evaluate")
    for protocol, n in expected.items():
        d = tmp_path / "eval" / protocol
        for f in ("metrics.json", "per_sequence.csv", "traces.csv", "foot_height.png", "speed.png",
                  "metrics.png", "config.yaml"):
            assert (d / f).stat().st_size > 0, f
        m = json.loads((d / "metrics.json").read_text())
        assert m["protocol"] == protocol and m["profile"] == "smoke" and m["data"].startswith("embedded")
        assert m["runtime"] == "torch"  # eval.runtime, recorded
        assert m["order"] == ["incontext_15f", "adaln_15f"] and set(m["models"]) == set(m["order"])
        assert set(m["skipped"]) == {"dip"}
        assert m["metric_config"] == MetricConfig().to_dict()
        for name, s in m["models"].items():
            assert REALISM_KEYS <= set(s) and s["num_sequences"] == n, (protocol, name)
            assert s["num_steps"] == 2 and s["required_frames"] == 2
            assert s["checkpoint"] == str(tmp_path / "models" / name / "model.ckpt")
        assert REALISM_KEYS <= set(m["ground_truth"])
        rows = pd.read_csv(d / "per_sequence.csv")
        assert (rows["row"] == "incontext_15f").sum() == n * (2 if protocol == "cbg" else 1)  # + unguided
    r = json.loads((tmp_path / "eval/realism/metrics.json").read_text())
    assert r["initial_states"]["subsets"] == {"HumanEva": {"requested": 2, "available": 0, "selected": 0},
                                              "SFU": {"requested": 2, "available": 6, "selected": 2}}
    assert r["num_frames"] == 30 and r["initial_states"]["chunk_frames"] == 30
    c = json.loads((tmp_path / "eval/cbg/metrics.json").read_text())
    assert CONTROL <= set(c["models"]["incontext_15f"]) and set(c["unguided"]) == {"incontext_15f", "adaln_15f"}
    assert c["settings"]["guidance_mode"] == "projection" and c["settings"]["max_dv"] == 1.0  # eval.cbg reaches the run

    # the DVC way: one part per (protocol, model), then gather: the same report
    parts = [*ev[:-2], f"eval.out_dir={tmp_path}/eval_parts", "eval.models=[incontext_15f,adaln_15f,dip]"]
    for name in ("incontext_15f", "adaln_15f", "dip"):
        run_pipeline("evaluate.py", *parts, "eval.protocol=[realism,impulses,cbg]", f"eval.part={name}",
                     f"hydra.run.dir={tmp_path}/hydra/part_{name}")
    run_pipeline("evaluate.py", *parts, "eval.protocol=[realism,impulses,cbg]", "eval.gather=true",
                 f"hydra.run.dir={tmp_path}/hydra/gather")
    timing = ("generate_s", "frames_per_s")
    strip = lambda m: {k: (strip(v) if isinstance(v, dict) else v) for k, v in m.items() if k not in timing}  # noqa: E731
    for protocol in expected:
        whole, gathered = (json.loads((tmp_path / d / protocol / "metrics.json").read_text()) for d in ("eval", "eval_parts"))
        assert strip(gathered) == strip(whole), protocol
        a, b = (pd.read_csv(tmp_path / d / protocol / "per_sequence.csv") for d in ("eval", "eval_parts"))
        pd.testing.assert_frame_equal(a.drop(columns=[c for c in a if c in timing]), b.drop(columns=[c for c in b if c in timing]))

    run_pipeline("tables.py", *common, f"eval.out_dir={tmp_path}/eval",  # the adaptation tables: test_tables.py
          f"eval.tables.out_dir={tmp_path}/tables", "eval.tables.adapt_protocols=[]",
          f"hydra.run.dir={tmp_path}/hydra/tables")
    for name in ("table1_realism", "table2_impulses", "cbg_control"):
        for ext in ("md", "csv", "tex"):
            text = (tmp_path / "tables" / f"{name}.{ext}").read_text()
            assert "smoke" in text and "NOT a reproduction" in text and "runtime: torch" in text, (name, ext)
        assert (tmp_path / "tables" / "figures" / f"{name}_bars.png").stat().st_size > 0


CONTROL = {"velocity_error", "facing_error_deg", "by_speed", "by_direction"}


def test_summary_counts_non_finite_sequences():
    from primal.eval.protocols import finite_means_by_group

    s = finite_means_by_group({"asr": np.array([0.1, np.nan, 0.3, 0.2]), "ard": np.array([1.0, 2.0, np.inf, 3.0])},
                              {"subset": ["a", "a", "b", "b"]})
    assert s["non_finite"] == 2 and s["num_sequences"] == 4
    assert s["asr"] == pytest.approx(0.2) and s["ard"] == pytest.approx(2.0)
    assert s["by_subset"]["a"]["num_sequences"] == 2


def test_merge_metrics_unites_models_and_rejects_parts_of_different_runs():
    from primal.eval.protocols import merge_metrics

    gt = {"asr": 0.01, "num_sequences": 2}
    a = {"protocol": "cbg", "settings": {"seed": 0}, "ground_truth": gt, "models": {"b": {"asr": 1}},
         "unguided": {"b": {"asr": 2}}, "diverged": {}, "skipped": {}, "order": ["b"]}
    b = {**a, "models": {}, "unguided": {}, "skipped": {"a": "no checkpoint"}, "order": []}
    c = {**a, "models": {"c": {"asr": 3}}, "unguided": {}, "order": ["c"]}
    m = merge_metrics([a, b, c], ["a", "c", "b"])
    assert list(m["models"]) == ["c", "b"] and m["order"] == ["c", "b"] and m["skipped"] == {"a": "no checkpoint"}
    assert m["unguided"] == {"b": {"asr": 2}} and m["diverged"] == {} and m["ground_truth"] == gt
    with pytest.raises(ValueError, match="differs from part 0 in settings"):
        merge_metrics([a, {**c, "settings": {"seed": 1}}], ["b", "c"])
    with pytest.raises(ValueError, match="differs from part 0 in runtime"):  # parts on another runtime
        merge_metrics([{**a, "runtime": "torch"}, {**c, "runtime": "onnx-int8"}], ["b", "c"])
