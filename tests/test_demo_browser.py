"""The demo page in a real headless Chromium (Debian's chromium + chromedriver, via selenium):
the body is drawn, and a click on an impulse button reaches the rollout."""
from __future__ import annotations

import time
from pathlib import Path

import pytest
import torch

from demo_fakes import free_port, init_fn, tiny_rollout
from primal.demo.controls import Settings
from primal.demo.headless import CHROMIUM, body_pixels, browsing, find_button, settled_image, wait_frames
from primal.rollout.impulses import apply_impulse, load_impulses

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason=f"{CHROMIUM} not installed (apt install chromium "
                                                                     "chromium-driver; .ci/run does)")
pytestmark = [pytestmark, pytest.mark.slow]  # a real headless Chromium: the slow suite
IMPULSES = load_impulses(ROOT / "conf/control/impulses.yaml")



@pytest.fixture(scope="module")
def demo():
    from primal.demo.session import DemoSession

    torch.set_num_threads(1)
    ro = tiny_rollout()
    # without re-planning the kicked segment continues the previous one, so its seed can be checked
    # exactly against the previous segment's next seed (re-planning: tests/test_demo.py)
    session = DemoSession(ro, init_fn(ro.body), IMPULSES, Settings(num_steps=2), port=free_port(), replan=False)
    kicked = []  # (snapshot, previous segment, segment) of every segment generated with an impulse
    last = {}

    def watch(snap, seg):
        if snap.impulse is not None:
            kicked.append((snap, last.get("seg"), seg))
        last["seg"] = seg
    session.producer.on_segment.append(watch)
    with browsing(session) as (driver, canvas):
        yield session, driver, canvas, kicked


def test_server_is_loopback(demo):
    session = demo[0]
    assert session.server.get_host() == "127.0.0.1"


def test_screenshot_shows_the_body(demo):
    session, driver, canvas, _ = demo
    find_button(driver, "left kick")
    wait_frames(session, 30)
    session.player.paused = True
    try:
        shown = settled_image(canvas)  # the last pose has reached the page and rendered
        session.page.body.visible = False
        hidden = settled_image(canvas)
        session.page.body.visible = True
    finally:
        session.player.paused = False
    changed, total = body_pixels(shown, hidden)
    # the follow camera frames the body in the middle of the view: a random-weight model's (possibly
    # crouched) body covers 1-6 % of the central box; none of it changes without the body
    assert changed > 0.003 * total, f"only {changed} of {total} central pixels change when the body is hidden"
    # and the body adds pixels of the mannequin's clay colour (floor and shadow are grey; the page's
    # other reddish pixels, e.g. the axes gizmo, are in both views)
    clay = lambda im: int(((im[..., 0].astype(int) - im[..., 2]) > 60).sum())  # noqa: E731
    assert clay(shown) - clay(hidden) > 200, (clay(shown), clay(hidden))


def test_impulse_button_click_reaches_the_rollout(demo):
    session, driver, _, kicked = demo
    button = find_button(driver, "left kick")
    t_click = session.controls.clock()
    button.click()
    end = time.monotonic() + 60
    ev = None
    while time.monotonic() < end:
        evs = [e for e in session.controls.events if e.kind == "impulse" and e.t >= t_click]
        if evs and evs[0].t_played is not None:
            ev = evs[0]
            break
        time.sleep(0.05)
    assert ev is not None, "the click did not reach the server / the impulse never played"
    assert ev.value == "left_kick" and ev.latency > 0
    snap, prev, seg = next(k for k in kicked if ev.id in k[0].events)
    assert snap.impulse.name == "left_kick" and seg.index == ev.segment and prev.index == seg.index - 1
    # the segment starts from the previous one's next seed with the impulse added
    ro = session.producer.rollout
    expect = apply_impulse(ro.next_seed(prev, session.producer.betas), IMPULSES["left_kick"])
    torch.testing.assert_close(seg.seed, expect, rtol=0, atol=1e-6)


def wait_for(pred, timeout: float = 30.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def test_direction_pad_and_hotkey_reach_the_controls(demo):
    from selenium.webdriver.common.action_chains import ActionChains

    session, driver, canvas, _ = demo
    c = session.controls
    n = len(c.events)
    find_button(driver, "↑").click()  # away from the camera, which looks at the body from +x, +z
    assert wait_for(lambda: c.settings.steer), "the pad did not turn steering on"
    cam = session.server.initial_camera
    from primal.demo.scene import camera_yaw
    assert abs(((c.settings.direction - camera_yaw(cam.position, cam.look_at)) + 180) % 360 - 180) <= 5
    assert any(e.kind == "settings" and "direction" in e.value for e in list(c.events)[n:])
    canvas.click()  # focus the page, then the hotkey of the first impulse (sorted: flip_back)
    ActionChains(driver).send_keys("1").perform()
    assert wait_for(lambda: any(e.kind == "impulse" and e.value == "flip_back" for e in list(c.events)[n:])), \
        "hotkey 1 did not queue the first impulse"
