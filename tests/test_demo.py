"""`primal demo` without a browser: the per-segment impulse hook, controls, producer/player,
recording and the CLI (tests/test_demo_browser.py drives the page in headless Chromium)."""
from __future__ import annotations

import json
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from demo_fakes import init_fn, standing_init, tiny_rollout
from primal.data.loading import load_motion
from primal.demo.controls import Controls, GoalWeights, Settings
from primal.demo.recording import Recorder
from primal.demo.stream import LEAD, Player, Producer, Stats
from primal.rollout.impulses import apply_impulse, load_impulses

ROOT = Path(__file__).resolve().parents[1]
IMPULSES = load_impulses(ROOT / "conf/control/impulses.yaml")


def rss_mb() -> float:
    """Resident set size of this process now (Linux /proc)."""
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    import resource
    return pages * resource.getpagesize() / 2 ** 20


def run_segments(rollout, frames, impulse=None, guidance=None):
    transl, rot, betas = standing_init(rollout.body)
    with torch.inference_mode():
        return list(rollout.segments(transl, rot, betas, frames, generator=torch.Generator().manual_seed(3),
                                     impulse=impulse, guidance_schedule=guidance))


# --- the rollout's per-segment impulse ------------------------------------------------------------
@pytest.mark.parametrize("imp", [None, IMPULSES["left_kick"], [IMPULSES["flip_back"]]])
def test_impulse_forms_are_bit_identical(imp):
    """An Impulse / list / None behaves exactly as the callable giving it on segment 0 only."""
    ro = tiny_rollout()
    a = run_segments(ro, 60, impulse=imp)
    b = run_segments(ro, 60, impulse=lambda i: imp if i == 0 else None)
    assert len(a) == len(b) == 5
    for sa, sb in zip(a, b):
        for k in ("transl", "rotations", "joints", "seed"):
            assert torch.equal(getattr(sa, k), getattr(sb, k)), k


def test_impulse_callable_kicks_a_later_segment():
    ro = tiny_rollout()
    kick = IMPULSES["right_kick"]
    segs = run_segments(ro, 14 * 4, impulse=lambda i: kick if i == 2 else None)
    plain = run_segments(ro, 14 * 4)
    assert torch.equal(segs[1].seed, plain[1].seed)  # untouched before
    betas = standing_init(ro.body)[2]
    expect = apply_impulse(ro.next_seed(segs[1], betas), kick)
    torch.testing.assert_close(segs[2].seed, expect, rtol=0, atol=1e-6)
    assert not torch.allclose(segs[2].seed, ro.next_seed(segs[1], betas))


# --- controls -------------------------------------------------------------------------------------
def test_controls_apply_from_the_next_snapshot_and_queue_kicks():
    t = [0.0]
    c = Controls(IMPULSES, Settings(num_steps=5), clock=lambda: t[0])
    s0 = c.snapshot(0)
    assert s0.impulse is None and s0.events == () and s0.settings.num_steps == 5
    ev = c.update(steer=True, speed=2.0)
    k1, k2 = c.kick("left_kick"), c.kick("flip_back")
    s1 = c.snapshot(1)
    assert s1.settings.speed == 2.0 and s1.settings.steer and s1.impulse.name == "left_kick"
    assert set(s1.events) == {ev.id, k1.id}
    s2 = c.snapshot(2)
    assert s2.impulse.name == "flip_back" and s2.events == (k2.id,)
    assert c.snapshot(3).impulse is None
    t[0] = 0.4
    c.played(s1.events, frame=14)
    assert c.event(ev.id).latency == pytest.approx(0.4) and c.event(ev.id).frame == 14
    assert c.event(k1.id).segment == 1 and c.event(k2.id).latency is None
    with pytest.raises(KeyError, match="unknown impulse 'nope'"):
        c.kick("nope")
    with pytest.raises(ValueError, match="num_steps must be in 1..1000"):
        c.update(num_steps=0)


def test_producer_applies_a_control_from_the_next_segment():
    ro = tiny_rollout()
    c = Controls(IMPULSES, Settings(num_steps=2))
    p = Producer(ro, c, init_fn(ro.body), replan=False)
    p.step()
    c.kick("run_forward")
    c.update(num_steps=3)
    p.step()
    (s0, seg0), (s1, seg1) = p.recent
    assert s0.impulse is None and s1.impulse.name == "run_forward" and ro.cfg.num_steps == 3
    expect = apply_impulse(ro.next_seed(seg0, p.betas), IMPULSES["run_forward"])
    torch.testing.assert_close(seg1.seed, expect, rtol=0, atol=1e-6)


def test_replan_continues_from_the_first_dropped_frame():
    """A control with frames buffered: the frames after ``ahead`` are dropped and the rollout
    restarts from the first of them, which the new segment reproduces (then the impulse acts)."""
    ro = tiny_rollout()
    c = Controls(IMPULSES, Settings(num_steps=2))
    p = Producer(ro, c, init_fn(ro.body), ahead=3)
    first = p.step() + p.step()  # 28 frames buffered
    c.kick("left_kick")
    assert p._ready()
    new = p.step()
    assert p.splices == 1
    frames = [p.buffer.pop() for _ in range(len(p.buffer))]
    assert [f.index for f in frames] == list(range(3 + 14))  # 3 kept, then the new segment from frame 3
    assert frames[3] is new[0] and new[0].events and c.event(new[0].events[0]).kind == "impulse"
    np.testing.assert_allclose(new[0].transl, first[3].transl, atol=1e-5)
    np.testing.assert_allclose(new[0].joints, first[3].joints, atol=1e-4)
    assert not np.allclose(new[1].joints, first[4].joints, atol=1e-3)  # the kick and fresh noise


def kick_once(controls, name):
    """A conditioner that kicks ``name`` while the next segment is being made (before its first step)."""
    state = {"done": False}

    def conditioner(model, frame, index):
        if not state["done"]:
            state["done"] = True
            controls.kick(name)
        return model
    return conditioner


def test_a_control_cancels_the_segment_in_the_making():
    """A control during a segment's denoising with frames buffered: the segment is dropped between two
    steps and the re-plan starts at once from ``ahead`` frames on, as a re-plan would."""
    ro = tiny_rollout()
    c = Controls(IMPULSES, Settings(num_steps=2))
    p = Producer(ro, c, init_fn(ro.body), ahead=3)
    first = p.step() + p.step()  # 28 frames buffered
    p.conditioner = kick_once(c, "left_kick")
    assert p.step() == [] and p.cancels == 1 and len(p.buffer) == 3  # cut after frame 3, nothing added
    new = p.step()
    frames = [p.buffer.pop() for _ in range(len(p.buffer))]
    assert [f.index for f in frames] == list(range(3 + 14))
    assert frames[3] is new[0] and new[0].events and c.event(new[0].events[0]).kind == "impulse"
    np.testing.assert_allclose(new[0].transl, first[3].transl, atol=1e-5)


def test_a_control_with_too_few_frames_buffered_lets_the_segment_finish():
    """Cancelling would leave fewer frames than a segment's compute covers: the segment completes
    (and carries no event of the control, which waits for the next)."""
    ro = tiny_rollout()
    c = Controls(IMPULSES, Settings(num_steps=2))
    p = Producer(ro, c, init_fn(ro.body), ahead=3)
    p.step()
    while len(p.buffer) > 2:
        p.buffer.pop()
    p.conditioner = kick_once(c, "left_kick")
    done = p.step()
    assert len(done) == 14 and p.cancels == 0 and not done[0].events and c.has_pending()


def test_re_planning_starts_each_segment_early_enough_for_a_control_to_cut_it():
    """With ``replan`` the next segment starts ``LEAD`` frames before the buffer is down to ``ahead``,
    so a control arriving while it is generated still finds frames to cut; without, at ``ahead``."""
    ro = tiny_rollout()
    for replan, starts_at in ((True, 3 + LEAD), (False, 3)):
        p = Producer(ro, Controls(IMPULSES, Settings(num_steps=2)), init_fn(ro.body), ahead=3, replan=replan)
        p.step()
        ready = []
        while len(p.buffer):
            ready.append((len(p.buffer), p._ready()))
            p.buffer.pop()
        assert [n for n, r in ready if r] == list(range(starts_at, 0, -1))


def test_auto_ahead_covers_the_longest_recent_compute():
    stats = Stats()
    ro = tiny_rollout()
    p = Producer(ro, Controls(IMPULSES, Settings(num_steps=2)), init_fn(ro.body), stats=stats)
    assert p.ahead_frames() == 2  # nothing measured yet
    for s in [0.2] * 19 + [0.4]:  # a spike among the last 20 segments sets the buffer
        stats.segment(s, 14, 2)
    assert p.ahead_frames() == int(np.ceil(1.2 * 0.4 * 30)) + 1
    for s in [0.1] * 20:  # until it is 20 segments old
        stats.segment(s, 14, 2)
    assert p.ahead_frames() == int(np.ceil(1.2 * 0.1 * 30)) + 1


@pytest.mark.slow
def test_10000_frames_with_random_controls():
    """No NaN, never below the floor, keeps moving, memory flat: RSS grows < 40 MB from frame 2000
    to 10000 (the buffer, stats and event log are bounded; the producer keeps no frames).

    Random weights jump tens of cm between states, and inertialization blends such a jump at the
    seam over the next frames, which can dip below the floor; a trained model's seams are smooth.
    So this run keeps ground snapping (which holds every joint >= 1 cm) and turns inertialization
    off: it tests that nothing in the demo's path bypasses the rollout's floor."""
    ro = tiny_rollout()
    ro.cfg.inertialize = False
    c = Controls(IMPULSES, Settings(num_steps=2), GoalWeights())
    stats = Stats()
    p = Producer(ro, c, init_fn(ro.body), stats=stats, ahead=0)
    player = Player(p.buffer, c, stats)
    rng = random.Random(0)
    pelvis, lowest, rss = [], np.inf, {}
    window, last = [], None
    torch.set_num_threads(1)
    while stats.played < 10_000:
        r = rng.random()
        if r < 0.15:
            c.update(steer=rng.random() < 0.7, speed=rng.uniform(0, 3), direction=rng.uniform(-180, 180),
                     face_movement=rng.random() < 0.5, facing=rng.uniform(-180, 180))
        elif r < 0.25:
            c.kick(rng.choice(sorted(IMPULSES)))
        elif r < 0.3:
            c.update(num_steps=rng.randint(1, 4))
        elif r < 0.31:
            p.reset()
        if len(p.buffer) <= 20 or p._ready():
            p.step()
        for _ in range(rng.randint(5, 14)):  # the player drains at its own pace: re-plans drop frames
            if (f := player.tick()) is None:
                break
            if last is not None and f.epoch == last.epoch:
                assert f.index == last.index + 1, "the timeline skipped or repeated a frame"
            last = f
            assert np.isfinite(f.joints).all() and np.isfinite(f.transl).all() and np.isfinite(f.pose).all()
            lowest = min(lowest, float(f.joints[:, 1].min()))
            window.append(f.joints)
            if len(window) == 300:
                w = np.stack(window)
                pelvis.append(float(np.abs(np.diff(w, axis=0)).max(axis=(1, 2)).mean()))  # per-frame motion
                window = []
            if stats.played in (2000, 10_000):
                rss[stats.played] = rss_mb()
    assert lowest >= 0.0, f"a joint went {lowest:.4f} m below the floor"
    assert min(pelvis) > 1e-3, f"a 10 s window stood still (mean max joint step {min(pelvis):.2e} m/frame)"
    assert rss[10_000] - rss[2000] < 40, f"RSS grew {rss[10_000] - rss[2000]:.1f} MB over 8000 frames"
    assert len(c.events) <= c.events.maxlen and p.splices > 50


def test_auto_k_lowers_k_when_behind():
    ro = tiny_rollout(num_steps=8)
    c = Controls(IMPULSES, Settings(num_steps=8))
    p = Producer(ro, c, init_fn(ro.body), auto_k=True, min_k=2)
    p.stats.compute.extend([1.0, 1.0])  # 14 frames in 1 s: 0.47x real time
    p.stats.frames.extend([14, 14])
    p._adapt_k(8)
    assert 2 <= c.settings.num_steps < 8
    assert any(e.kind == "auto_k" for e in c.events)


# --- recording ------------------------------------------------------------------------------------
def test_recording_writes_a_file_the_readers_load(tmp_path):
    ro = tiny_rollout()
    c = Controls(IMPULSES, Settings(num_steps=2))
    stats = Stats()
    p = Producer(ro, c, init_fn(ro.body), stats=stats)
    player = Player(p.buffer, c, stats)
    rec = Recorder(ro.body)
    c.listeners.append(rec.event)
    player.on_frame.append(rec.frame)
    p.step()
    rec.start(p.betas)
    shown = []
    for i in range(4):
        if i == 1:
            c.kick("left_kick")
        p.step()
        while (f := player.tick()) is not None:
            shown.append(f)
    path = rec.save(tmp_path / "rec" / "session.npz", {"checkpoint": "tiny"})
    m = load_motion(path, ro.body, fps=30.0)
    assert m.num_frames == len(shown) == 14 * 5
    np.testing.assert_allclose(m.transl, np.stack([f.transl for f in shown]), atol=1e-4)
    np.testing.assert_allclose(m.body_pose, np.stack([f.pose[1:] for f in shown]), atol=1e-4)
    meta = json.loads((tmp_path / "rec" / "session.json").read_text())
    (kick,) = [e for e in meta["events"] if e["kind"] == "impulse"]
    assert kick["value"] == "left_kick" and kick["frame"] == 28 and kick["played_frame"] == 28  # buffer empty: the next segment
    assert meta["checkpoint"] == "tiny" and meta["frames"] == 70
    assert sorted(p.name for p in (tmp_path / "rec").iterdir()) == ["session.json", "session.npz"]


def test_recording_nothing_is_a_clear_error(tmp_path):
    rec = Recorder(tiny_rollout().body)
    with pytest.raises(ValueError, match="nothing recorded"):
        rec.save(tmp_path / "x.npz")
    assert not (tmp_path / "x.npz").exists()


# --- server and CLI -------------------------------------------------------------------------------
def test_session_binds_loopback_by_default(tmp_path):
    import socket
    import urllib.request

    from primal.demo.session import DemoSession

    ro = tiny_rollout()
    s = DemoSession(ro, init_fn(ro.body), IMPULSES, Settings(num_steps=2), port=18710)
    try:
        assert s.server.get_host() == "127.0.0.1" and s.url.startswith("http://127.0.0.1:")
        s.start()
        with urllib.request.urlopen(s.url, timeout=10) as r:
            assert r.status == 200
        port = s.server.get_port()
        other = [a[4][0] for a in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)
                 if not a[4][0].startswith("127.")]
        for addr in other[:1]:  # a non-loopback address of this machine does not answer
            with pytest.raises(OSError):
                socket.create_connection((addr, port), timeout=2).close()
    finally:
        s.stop()


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "primal.cli", "demo", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, env={"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"})


def test_cli_config_and_errors():
    out = run_cli("--cfg", "port=9001")
    assert out.returncode == 0 and "port: 9001" in out.stdout and "host: 127.0.0.1" in out.stdout
    out = run_cli("checkpoint=/nonexistent.ckpt")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "primal demo: error: checkpoint /nonexistent.ckpt not found: pass checkpoint=PATH "
        "(`dvc repro` trains models/<variant>/model.ckpt)"]
    out = run_cli("checkpoint=/nonexistent.ckpt", "host=0.0.0.0")
    assert "warning: serving on 0.0.0.0, not loopback" in out.stderr and out.returncode == 2


def test_a_failed_rollout_waits_for_reset():
    """A diverging segment is reported (not raised into the void) and Reset starts over."""
    from primal.rollout.generator import RolloutError

    ro = tiny_rollout()
    c = Controls(IMPULSES, Settings(num_steps=2))
    p = Producer(ro, c, init_fn(ro.body))
    p.step()
    real = p._it

    def failing():
        raise RolloutError("motion diverged in sequence 0 at segment 1")
        yield
    p._it = failing()
    p.start()
    try:
        deadline = time.monotonic() + 10
        while p.stats.error is None and time.monotonic() < deadline:
            p.buffer.pop()
        assert "diverged" in p.stats.error and not p._ready()
        p.reset()
        while p.epoch < 1 and time.monotonic() < deadline + 10:
            p.buffer.pop()
        assert p.epoch == 1 and p.thread.is_alive()
    finally:
        p.stop()
        real.close()


def test_stats_panel_says_when_behind():
    from primal.demo.scene import stats_markdown

    c = Controls(IMPULSES, Settings(num_steps=7))
    s = Stats()
    for _ in range(3):
        s.segment(0.2, 14, 7)
    assert "keeping up" in stats_markdown(s, c, 5, 7, now=100.0) and "K=7, torch)" in stats_markdown(s, c, 5, 7, 100.0)
    assert "(K=7, onnx-int8)" in stats_markdown(s, c, 5, 7, 100.0, runtime="onnx-int8")
    s.segment(1.0, 14, 7)
    s.segment(1.0, 14, 7)
    assert "behind real time" in stats_markdown(s, c, 0, 40, now=100.0)


def test_session_records_from_the_start_and_saves_on_stop(tmp_path):
    from primal.demo.session import DemoSession

    ro = tiny_rollout()
    out = tmp_path / "session.npz"
    s = DemoSession(ro, init_fn(ro.body), IMPULSES, Settings(num_steps=2), port=18711, record_path=out, record=True)
    s.start()
    try:
        deadline = time.monotonic() + 30
        while s.stats.played < 40 and time.monotonic() < deadline:
            time.sleep(0.05)
        s.controls.kick("flip_back")
        while s.stats.played < 80 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        saved = s.stop()
    assert saved == out
    m = load_motion(out, ro.body, fps=30.0)
    meta = json.loads(out.with_suffix(".json").read_text())
    assert m.num_frames == meta["frames"] >= 80
    kinds = [e["kind"] for e in meta["events"]]
    assert kinds[0] == "record" and "impulse" in kinds


def test_unknown_adaptor_is_a_clear_error():
    from primal.demo.extensions import load_extension

    with pytest.raises(ValueError, match="no demo controls registered for adaptor 'wave'"):
        load_extension("wave", None)
