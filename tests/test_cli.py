"""`primal generate`: config, errors, and the npz it writes round-trips through the project's reader."""
from __future__ import annotations

import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from bvh_files import rest_skeleton, walk_cycle, write_bvh, write_custom_map
from fakes import fake_workspace, run_pipeline
from primal import cli
from primal.body.models import MannequinBody
from primal.body.rotations import aa_to_mat
from primal.data.bvh import read_joint_map
from primal.data.loading import load_motion
from primal.data.store import MotionStore
from primal.eval.metrics import MetricConfig, ancr, asr
from primal.io.export import read_joints, read_meta, write_amass_npz

ROOT = Path(__file__).resolve().parents[1]
TOL = 1e-4


@pytest.fixture(scope="module")
def body():
    return MannequinBody()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A smoke checkpoint trained by pipelines/pretrain.py on a fake store (once per module)."""
    tmp = fake_workspace(tmp_path_factory.mktemp("cli"))
    run_pipeline("pretrain.py", "profile=smoke", f"data.store_dir={tmp}/store", f"data.report_dir={tmp}/reports",
                 f"train.ckpt_dir={tmp}/ckpt", f"train.out_dir={tmp}/out", f"train.report_dir={tmp}/report",
                 "train.max_steps=8", "train.ckpt_every=8", "tracking.enabled=false", f"hydra.run.dir={tmp}/hydra")
    ckpt = tmp / "out" / "model.ckpt"
    assert ckpt.is_file()
    return tmp, ckpt


def overrides(tmp: Path, ckpt: Path, name: str, *extra: str) -> list[str]:
    return [f"checkpoint={ckpt}", f"init.split={tmp}/store/test", f"out={tmp}/{name}.npz", "num_frames=33",
            "num_steps=3", "progress=false", *extra]


def run_generate(tmp, ckpt, name, *extra):
    log = io.StringIO()
    out = cli.generate(cli.compose(overrides(tmp, ckpt, name, *extra)), out=log)
    return out, log.getvalue()


def assert_round_trip(path: Path, out, body, i: int = 0) -> None:
    m = load_motion(path, body)
    assert m.fps == 30.0 and m.model_type == "smplx" and m.num_frames == out.transl.shape[1]
    np.testing.assert_allclose(m.transl, out.transl[i].numpy(), atol=TOL)
    rot = aa_to_mat(torch.from_numpy(np.concatenate([m.root_orient[:, None], m.body_pose], 1)))
    np.testing.assert_allclose(rot.numpy(), out.rotations[i].numpy(), atol=TOL)
    np.testing.assert_allclose(m.betas, out.betas[i].numpy(), atol=1e-6)
    np.testing.assert_allclose(read_joints(path), out.joints[i].numpy(), atol=TOL)
    with torch.no_grad():  # the stored joints are FK of the stored parameters
        fk = body.joints(torch.from_numpy(m.betas[:10]), torch.from_numpy(m.transl),
                         torch.from_numpy(m.root_orient), torch.from_numpy(m.body_pose))
    np.testing.assert_allclose(fk.numpy(), out.joints[i].numpy(), atol=TOL)


# --- fast: config and argument handling (no model) -------------------------------------------
def test_config_composes_with_defaults_and_overrides():
    cfg = cli.compose(["goal.speed=1.5", "init.frame=3", "goal.schedule=[{frame: 28, direction: 90}]"])
    assert cfg["checkpoint"] == "models/incontext_15f_long/model.ckpt"  # the frozen motor model,
    assert (Path(__file__).resolve().parents[1] / cfg["checkpoint"]).is_file()  # in git: a clone has it untrained
    assert cfg["out"] == "outputs/generated.npz" and cfg["num_frames"] == 240 and cfg["num_steps"] == 50
    assert cfg["init"] == {"file": None, "frame": 3, "split": "data/prepared/test", "split_index": 0}
    assert cfg["betas"] is None and cfg["impulse"] is None
    assert set(cfg["control"]["impulses"]) == {"left_kick", "right_kick", "run_forward", "flip_back", "roll_forward"}
    assert cfg["goal"]["schedule"] == [{"frame": 28, "direction": 90}]


def test_bad_override_is_one_line_error(capsys):
    assert cli.main(["generate", "no_such_key=1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("primal generate: error:") and "no_such_key" in err and err.count("\n") == 1


def test_missing_checkpoint_says_dvc_repro(tmp_path, capsys):
    assert cli.main(["generate", f"checkpoint={tmp_path}/none.ckpt", "progress=false"]) == 2
    err = capsys.readouterr().err
    assert "none.ckpt" in err and "dvc repro" in err


def test_unknown_impulse_lists_known(tmp_path, capsys):
    assert cli.main(["generate", "impulse=moonwalk", f"checkpoint={tmp_path}/none.ckpt"]) == 2
    err = capsys.readouterr().err
    assert "moonwalk" in err and "left_kick" in err and "roll_forward" in err


def test_help_and_print_config(capsys):
    assert cli.main(["generate", "--help"]) == 0
    assert "usage: primal generate" in capsys.readouterr().out
    assert cli.main(["generate", "--cfg", "num_frames=7"]) == 0
    assert "num_frames: 7" in capsys.readouterr().out
    assert cli.main(["dance"]) == 2
    assert "known: generate, render, export, study, demo" in capsys.readouterr().err
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    assert all(f"  {c} " in out for c in cli.COMMANDS)


def test_exporter_writes_z_up_amass_layout(tmp_path, body):
    g = np.random.default_rng(0)
    transl, aa, betas = g.normal(size=(12, 3)), g.normal(0, 0.4, (12, 22, 3)), g.normal(size=16)
    joints = np.asarray(body.joints(torch.tensor(betas[:10]).float(), torch.tensor(transl).float(),
                                    torch.tensor(aa[:, 0]).float(), torch.tensor(aa[:, 1:]).float()).detach())
    path = write_amass_npz(tmp_path / "m.npz", transl, aa, betas, body, joints=joints, meta={"seed": 3})
    with np.load(path) as z:
        assert {"poses", "trans", "betas", "mocap_frame_rate", "gender", "surface_model_type", "joints"} <= set(z.files)
        assert z["poses"].shape == (12, 165) and float(z["mocap_frame_rate"]) == 30.0
        assert str(z["surface_model_type"]) == "smplx" and str(z["gender"]) == "neutral"
        np.testing.assert_allclose(z["joints"][..., 2], joints[..., 1], atol=1e-6)  # Z-up: height is z
    m = load_motion(path, body)
    np.testing.assert_allclose(m.transl, transl, atol=1e-5)
    np.testing.assert_allclose(read_joints(path), joints, atol=1e-6)
    assert read_meta(path) == {"seed": 3}
    assert not list(tmp_path.glob(".m.npz*"))  # atomic: no temp left


# --- with a trained checkpoint -----------------------------------------------------------------
@pytest.mark.slow
def test_generate_from_test_split_round_trips(trained, body):
    tmp, ckpt = trained
    out, log = run_generate(tmp, ckpt, "split", "init.split_index=1", "init.frame=4")
    assert out.transl.shape == (1, 33, 3) and out.rotations.shape == (1, 33, 22, 3, 3)
    assert log.count("segment ") == 3 and "frames/s" in log and "x real time" in log
    assert_round_trip(out.paths[0], out, body)
    # the first frame is the initial frame (rotations as stored; lifted to 1 cm above the floor)
    seq = MotionStore(tmp / "store/test").sequence(1)
    np.testing.assert_allclose(out.rotations[0, 0].numpy(), aa_to_mat(torch.from_numpy(seq["pose"][4].copy())).numpy(),
                               atol=1e-5)
    np.testing.assert_allclose(out.transl[0, 0, [0, 2]].numpy(), seq["transl"][4, [0, 2]], atol=1e-5)
    with torch.no_grad():
        j45 = body.joints(torch.from_numpy(seq["betas"][:10].copy()), torch.from_numpy(seq["transl"][4:6].copy()),
                          torch.from_numpy(seq["pose"][4:6, 0].copy()), torch.from_numpy(seq["pose"][4:6, 1:].copy()))
    lift = 0.01 - float(j45[..., 1].min())  # the two initial frames are lifted to 1 cm
    assert abs(float(out.transl[0, 0, 1]) - (float(seq["transl"][4, 1]) + lift)) < 1e-5
    meta = read_meta(out.paths[0])
    assert meta["settings"]["num_steps"] == 3 and "timing" in meta
    report = json.loads((tmp / "split.json").read_text())
    (motion,) = report["motion"]  # what the motion did, recomputed here from the returned joints
    pelvis = out.joints[0, :, 0].numpy()
    v = (pelvis[-1, [0, 2]] - pelvis[30, [0, 2]]) * 30.0 / (33 - 1 - 30)
    assert motion["from_frame"] == 30 and "motion (sample 0, from frame 30)" in log
    np.testing.assert_allclose(motion["mean_velocity_xz_m_per_s"], v, rtol=1e-4, atol=1e-5)
    assert motion["lowest_joint_m"] == pytest.approx(float(out.joints[0, ..., 1].min()), abs=1e-6)
    cfg = MetricConfig()
    assert motion["asr"] == pytest.approx(float(asr(out.joints, cfg).values[0]), abs=1e-12)
    assert motion["ancr"] == pytest.approx(float(ancr(out.joints, cfg).values[0]), abs=1e-12)


@pytest.mark.slow
def test_temperature_changes_the_motion_is_recorded_and_a_bad_one_is_one_line(trained, capsys):
    tmp, ckpt = trained
    plain, _ = run_generate(tmp, ckpt, "cold")
    hot, _ = run_generate(tmp, ckpt, "hot", "temperature=2.0", "temperature_from_t=0")
    settings = read_meta(hot.paths[0])["settings"]
    assert settings["temperature"] == 2.0 and settings["temperature_from_t"] == 0
    free = OmegaConf.load(Path(__file__).parents[1] / "conf" / "sampler" / "free_motion.yaml")  # the default
    assert {k: read_meta(plain.paths[0])["settings"][k] for k in free} == dict(free)
    assert not torch.allclose(plain.joints[0, 2:], hot.joints[0, 2:], atol=1e-3)
    assert cli.main(["generate", f"checkpoint={ckpt}", f"init.split={tmp}/store/test", "temperature=0",
                     "progress=false"]) == 2
    err = capsys.readouterr().err
    assert str(ckpt) in err and "temperature must be a positive number" in err and err.count("\n") == 1


@pytest.mark.slow
def test_generate_from_a_motion_file_with_controls(trained, body):
    tmp, ckpt = trained
    seq = MotionStore(tmp / "store/test").sequence(0)
    clip = write_amass_npz(tmp / "clip.npz", seq["transl"][:20], seq["pose"][:20], seq["betas"], body)
    plain, _ = run_generate(tmp, ckpt, "file_plain", f"init.file={clip}", "init.frame=6")
    controlled, log = run_generate(tmp, ckpt, "file_ctrl", f"init.file={clip}", "init.frame=6", "impulse=left_kick",
                                   "goal.speed=2.0", "goal.direction=90",
                                   "goal.schedule=[{frame: 14, speed: 0.5, direction: 180}]",
                                   "betas=random", "num_samples=2")
    assert len(controlled.paths) == 2 and all(p.is_file() for p in controlled.paths)
    assert "impulse left_kick" in log and "guidance on" in log
    for i in range(2):
        assert_round_trip(controlled.paths[i], controlled, body, i)
    assert not torch.allclose(controlled.betas[0], controlled.betas[1])
    np.testing.assert_allclose(plain.rotations[0, 0].numpy(), aa_to_mat(torch.from_numpy(seq["pose"][6].copy())).numpy(),
                               atol=1e-5)
    assert not torch.allclose(plain.joints[0, 14:], controlled.joints[0, 14:], atol=1e-3)


@pytest.mark.slow
def test_bad_init_file_and_frame(trained, tmp_path, capsys):
    tmp, ckpt = trained
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    assert cli.main(["generate", f"checkpoint={ckpt}", f"init.file={bad}", "progress=false"]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "not an npz archive" in err
    assert cli.main(["generate", f"checkpoint={ckpt}", f"init.split={tmp}/store/test", "init.frame=59",
                     "progress=false"]) == 2
    assert "init.frame=59" in capsys.readouterr().err
    assert cli.main(["generate", f"checkpoint={ckpt}", f"init.split={tmp_path}/nothing"]) == 2
    assert "dvc repro prepare" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("skeleton", ["100style", "lafan1", "custom"])
def test_generate_from_a_bvh_of_each_skeleton(trained, body, tmp_path, capsys, skeleton):
    """`primal generate init.file=<bvh>` seeds from a 100STYLE, a LAFAN1 and a user-mapped skeleton
    (`bvh.joint_map=`): the first frame is the file's pose at init.frame; without the map the custom
    one is refused in one line that says how to pass it."""
    tmp, ckpt = trained
    rest, _ = rest_skeleton(body)
    root, euler = walk_cycle(rest)
    clip = write_bvh(tmp_path / f"{skeleton}.bvh", body, skeleton, root, euler)
    extra = [f"bvh.joint_map={write_custom_map(tmp_path / 'map.yaml')}"] if skeleton == "custom" else []
    out, log = run_generate(tmp, ckpt, f"bvh_{skeleton}", f"init.file={clip}", "init.frame=6", *extra)
    seed = load_motion(clip, body, joint_map=read_joint_map(tmp_path / "map.yaml") if extra else None)
    pose = np.concatenate([seed.root_orient[6:7], seed.body_pose[6]])
    np.testing.assert_allclose(out.rotations[0, 0].numpy(), aa_to_mat(torch.from_numpy(pose)).numpy(), atol=1e-5)
    assert str(clip) in log
    if skeleton == "custom":
        assert cli.main(["generate", f"checkpoint={ckpt}", f"init.file={clip}", "progress=false"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "unknown skeleton" in err and "bvh.joint_map=" in err


@pytest.mark.slow
def test_generate_on_the_onnx_runtime_follows_torch(trained):
    """`primal generate runtime=onnx`: the checkpoint's graph, cached beside it (and reused), gives the
    torch rollout's joints within 1 mm; the runtime is in the report."""
    pytest.importorskip("onnxruntime")
    tmp, ckpt = trained
    ref, _ = run_generate(tmp, ckpt, "rt_torch")
    got, log = run_generate(tmp, ckpt, "rt_onnx", "runtime=onnx")
    assert "runtime onnx" in log and float((got.joints - ref.joints).norm(dim=-1).max()) < 1e-3
    cached = sorted((ckpt.parent / ".onnx" / ckpt.stem).glob("denoiser.onnx.*.onnx"))
    assert len(cached) == 1
    run_generate(tmp, ckpt, "rt_onnx2", "runtime=onnx")
    assert sorted((ckpt.parent / ".onnx" / ckpt.stem).glob("*.onnx")) == cached
    report = json.loads((tmp / "rt_onnx.json").read_text())
    assert report["config"]["runtime"] == "onnx"


@pytest.mark.slow
def test_console_script_process_is_deterministic(trained, body):
    """`python -m primal.cli generate ...` in a fresh process writes what the in-process run makes."""
    tmp, ckpt = trained
    extra = ("impulse=run_forward", "goal.speed=1.0", "seed=5")
    ref, _ = run_generate(tmp, ckpt, "inproc", *extra)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT / "src")}
    res = subprocess.run([sys.executable, "-m", "primal.cli", "generate", *overrides(tmp, ckpt, "proc", *extra)],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.count("segment ") == 3 and "frames/s" in res.stdout
    assert_round_trip(tmp / "proc.npz", ref, body)
    other, _ = run_generate(tmp, ckpt, "seed6", "impulse=run_forward", "goal.speed=1.0", "seed=6")
    assert not math.isclose(float(other.transl.sum()), float(ref.transl.sum()), rel_tol=1e-6)
