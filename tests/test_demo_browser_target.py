"""A target adaptor's demo in a real headless Chromium: a scripted mouse click on the floor reaches
the server, sets the world target where the pixel's ray meets the floor, and the next generated
segment samples the target adaptor bound to that target."""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from adapt_fakes import write_base_checkpoint
from demo_fakes import free_port, init_fn
from primal.demo.adaptor_controls import TargetControls, floor_point
from primal.demo.controls import Settings
from primal.demo.headless import CHROMIUM, browsing, click_canvas, find_button, wait_frames
from primal.models.adapt.checkpoint import load_base, save_adaptor
from primal.models.adapt.conditioners import target_in_frame
from primal.models.adapt.factory import build_adaptor
from primal.models.adapt.guided import GuidedAdaptor
from primal.rollout.factory import load_generator
from primal.rollout.impulses import load_impulses

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason=f"{CHROMIUM} not installed (apt install chromium "
                                                                     "chromium-driver; .ci/run does)")
pytestmark = [pytestmark, pytest.mark.slow]  # a real headless Chromium: the slow suite
CLICK = (0.3, 0.85)  # canvas fraction (x right, y down): the floor in front of and left of the avatar


class RecordingTargetControls(TargetControls):
    """TargetControls that keep every click ray and every conditioner call (for the assertions)."""

    def __init__(self, rollout, cfg):
        super().__init__(rollout, cfg)
        self.rays: list[tuple[np.ndarray, np.ndarray]] = []
        self.calls: list[tuple[int, object, object]] = []  # (segment index, frame, model)

    def click(self, ray_origin, ray_direction, controls=None):
        self.rays.append((np.asarray(ray_origin, float), np.asarray(ray_direction, float)))
        return super().click(ray_origin, ray_direction, controls)

    def conditioner(self, model, frame, segment_index):
        out = super().conditioner(model, frame, segment_index)
        self.calls.append((segment_index, frame, out))
        return out


def pixel_ray(camera, fx: float, fy: float) -> tuple[np.ndarray, np.ndarray]:
    """The scene ray (origin, unit direction) through canvas fraction (fx, fy) of a viser client's
    perspective camera (vertical ``fov``, ``aspect`` = width / height)."""
    pos, look, up = (np.asarray(v, float) for v in (camera.position, camera.look_at, camera.up_direction))
    f = (look - pos) / np.linalg.norm(look - pos)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    h = math.tan(camera.fov / 2)
    d = f + (2 * fx - 1) * h * camera.aspect * r + (1 - 2 * fy) * h * u
    return pos, d / np.linalg.norm(d)


def stable(value, dt: float = 0.2) -> bool:
    v = value()
    time.sleep(dt)
    return value() == v


def wait_for(pred, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.05)



@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    from primal.demo.session import DemoSession

    torch.set_num_threads(1)
    tmp = tmp_path_factory.mktemp("target_browser")
    base = write_base_checkpoint(tmp / "base.ckpt")
    net, _ = load_base(base)
    save_adaptor(tmp / "target.pt", build_adaptor(net, "controlnet", "target", 1), base, labels=[],
                 config={"gamma": 1.5})
    rollout = load_generator(str(base), num_steps=2)
    controls = RecordingTargetControls(rollout, {"checkpoint": str(tmp / "target.pt")})
    session = DemoSession(rollout, init_fn(rollout.body), load_impulses(ROOT / "conf/control/impulses.yaml"),
                          Settings(num_steps=2), port=free_port(), extensions=[controls])
    with browsing(session) as (driver, canvas):
        yield session, controls, driver, canvas


def test_a_click_on_the_floor_sets_the_target_of_the_next_segment(demo):
    session, controls, driver, canvas = demo
    assert session.server.get_host() == "127.0.0.1"
    find_button(driver, "Reset (new initial state)")  # the GUI (and the click filter sent with it) is up
    wait_frames(session, 15, timeout=60)
    assert controls.target is None and all(m is session.producer.rollout.model for _, _, m in controls.calls)
    session.player.paused = True  # the world (follow camera) holds still: the click's scene point is exact
    try:
        # the click ray is in scene coordinates (camera only); the server maps it back to the world
        # with its current world offset, which holds still once the player has stopped
        wait_for(lambda: stable(lambda: session.stats.played), 5, "the paused player to stop")
        clients = list(session.server.get_clients().values())
        assert len(clients) == 1, f"{len(clients)} clients connected"
        cam = clients[0].camera
        wait_for(lambda: stable(lambda: (tuple(cam.position), tuple(cam.look_at), cam.fov, cam.aspect)), 10,
                 "the page's camera to hold still")
        origin, direction = pixel_ray(cam, *CLICK)
        expect = floor_point(origin, direction)
        assert expect is not None, "the chosen pixel does not look at the floor"
        offset = session.page.world_offset.copy()

        click_canvas(driver, canvas, *CLICK)
        wait_for(lambda: controls.target is not None, 15, "the click to reach TargetControls.click "
                 f"({len(controls.rays)} rays received)")
        n = len(controls.calls)
    finally:
        session.player.paused = False
    (ray_o, ray_d), = controls.rays
    np.testing.assert_allclose(ray_o, origin, atol=1e-3, err_msg="the click ray does not start at the camera")
    angle = math.degrees(math.acos(np.clip(ray_d @ direction / np.linalg.norm(ray_d), -1, 1)))
    assert angle < 0.5, f"the click ray is {angle:.2f} deg off the ray through canvas fraction {CLICK}"
    target = controls.target.numpy()
    assert np.isfinite(target).all() and target.shape == (2,)
    world = expect - offset
    # one pixel at ~3 m is ~4 mm; the floor point moves ~1 cm per 0.1 deg of the ray
    np.testing.assert_allclose(target, world[[0, 2]], atol=0.03, err_msg="the target is not where the pixel's ray "
                               "meets the floor (minus the follow camera's world offset)")
    assert any(e.kind == "target" and np.allclose(e.value, target) for e in session.controls.events)
    # the blue marker stands on the floor at the target, under /world (it moves with the floor)
    assert controls.marker is not None and controls.marker.name == "/world/target"
    np.testing.assert_allclose(np.asarray(controls.marker.position)[[0, 2]], target, atol=1e-6)

    wait_for(lambda: len(controls.calls) > n, 60, "the next segment after the click")
    _, frame, model = controls.calls[n]
    assert isinstance(model, GuidedAdaptor) and model.gamma == 1.5, f"the next segment sampled {type(model).__name__}"
    torch.testing.assert_close(model.y, target_in_frame(torch.as_tensor(target), frame))
    wait_frames(session, 30, timeout=60)  # the guided segments play: the page stays alive
    assert session.stats.error is None
