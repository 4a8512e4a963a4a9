"""Headless Chromium for the demo page (selenium, the ``browser`` extra): tests and the screenshot.

  python -m primal.demo.headless --out reports/demo/screenshot.png [--seconds 6] [key=value ...]
  python -m primal.demo.headless --out reports/demo/target_adaptor.png --click 0.3,0.85 adaptor=<target adaptor.pt>

serves ``primal demo`` with the overrides, opens it in headless Chromium (software WebGL), lets
the avatar move, pauses it and saves a screenshot of the 3-D view. ``--click FX,FY`` first clicks
the view there (fractions of its width and height: a target adaptor's floor target) and lets the
avatar move ``--after`` more seconds.
"""
from __future__ import annotations

from contextlib import contextmanager
from collections.abc import Iterator
from typing import Any

import argparse
import io
import sys
import time

import numpy as np

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"


def chrome(width: int = 1280, height: int = 800):
    """A headless Chromium driver (no network needed: viser serves its client from the wheel)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--use-gl=swiftshader",
              "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist", f"--window-size={width},{height}"):
        opts.add_argument(a)
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)


@contextmanager
def browsing(session, width: int = 1024, height: int = 700) -> Iterator[tuple[Any, Any]]:
    """Start ``session`` and open its page in headless Chromium -> (driver, canvas); both are
    closed afterwards."""
    session.start()
    driver = chrome(width, height)
    try:
        yield driver, open_page(driver, session.url)
    finally:
        driver.quit()
        session.stop()


def open_page(driver, url: str, timeout: float = 60.0):
    """Load ``url`` and wait for the 3-D (three.js) canvas; returns the canvas element."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as ec
    from selenium.webdriver.support.ui import WebDriverWait

    driver.get(url)
    return WebDriverWait(driver, timeout).until(
        ec.presence_of_element_located((By.CSS_SELECTOR, "canvas[data-engine^='three.js']")))


def find_button(driver, label: str, timeout: float = 60.0):
    """The GUI button whose text is ``label`` (once it is clickable)."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as ec
    from selenium.webdriver.support.ui import WebDriverWait

    xpath = f"//button[normalize-space(.)='{label}']"
    return WebDriverWait(driver, timeout).until(ec.element_to_be_clickable((By.XPATH, xpath)))


def click_canvas(driver, canvas, fx: float, fy: float) -> tuple[int, int]:
    """A real mouse click (pointer move, down, up at one spot) on the 3-D view at fraction (fx, fy)
    of its width and height (x right, y down); returns the clicked canvas pixel (CSS px)."""
    from selenium.webdriver.common.action_chains import ActionChains

    w, h = canvas.size["width"], canvas.size["height"]
    x, y = int(fx * w), int(fy * h)
    on_top = driver.execute_script("const [c, x, y] = arguments, r = c.getBoundingClientRect();"
                                   "const e = document.elementFromPoint(r.left + x, r.top + y);"
                                   "return e === c ? null : e.outerHTML.slice(0, 200);", canvas, x, y)
    if on_top is not None:
        raise RuntimeError(f"canvas pixel ({x}, {y}) is covered by {on_top}")
    ActionChains(driver).move_to_element_with_offset(canvas, x - w // 2, y - h // 2).click().perform()
    return x, y


def dismiss_notifications(driver) -> int:
    """Close the page's toasts (e.g. viser's "software WebGL" notice); returns how many."""
    from selenium.webdriver.common.by import By

    buttons = driver.find_elements(By.CSS_SELECTOR, "button.mantine-Notification-closeButton")
    for b in buttons:
        b.click()
    return len(buttons)


def canvas_image(canvas) -> np.ndarray:
    """(H, W, 3) uint8 screenshot of the 3-D view."""
    import imageio.v3 as iio

    return np.asarray(iio.imread(io.BytesIO(canvas.screenshot_as_png)))[..., :3]


def settled_image(canvas, timeout: float = 20.0, interval: float = 0.5) -> np.ndarray:
    """A screenshot of a static scene once the page has rendered it: two in a row are equal
    (software WebGL on a loaded machine can take seconds to catch up); the last one at ``timeout``."""
    last, end = canvas_image(canvas), time.monotonic() + timeout
    while time.monotonic() < end:
        time.sleep(interval)
        img = canvas_image(canvas)
        if np.array_equal(img, last):
            return img
        last = img
    return last


def body_pixels(shown: np.ndarray, hidden: np.ndarray, box: float = 0.5, tol: int = 30) -> tuple[int, int]:
    """Pixels of the central ``box`` fraction that differ (any channel by > ``tol``) between a view
    with the body and the same view without it: (changed, total). The follow camera looks at the
    pelvis, so the body stands in the middle of the view."""
    h, w = shown.shape[:2]
    y0, y1, x0, x1 = int(h * (1 - box) / 2), int(h * (1 + box) / 2), int(w * (1 - box) / 2), int(w * (1 + box) / 2)
    d = np.abs(shown[y0:y1, x0:x1].astype(int) - hidden[y0:y1, x0:x1].astype(int)).max(-1) > tol
    return int(d.sum()), int(d.size)


def wait_frames(session, n: int, timeout: float = 120.0) -> None:
    """Block until the player has shown ``n`` more frames (TimeoutError otherwise)."""
    target, end = session.stats.played + n, time.monotonic() + timeout
    while session.stats.played < target:
        if time.monotonic() > end:
            raise TimeoutError(f"the demo played {session.stats.played} frames in {timeout} s, expected {target}")
        time.sleep(0.05)


def main(argv=None) -> int:
    from primal.demo.cli import build, compose
    from primal.io_utils import atomic_path

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="reports/demo/screenshot.png")
    p.add_argument("--seconds", type=float, default=6.0, help="motion before the screenshot")
    p.add_argument("--click", help="FX,FY: click the 3-D view there (fractions, y down) after --seconds")
    p.add_argument("--after", type=float, default=2.0, help="motion after the click")
    p.add_argument("overrides", nargs="*", help="conf/demo.yaml overrides")
    a = p.parse_args(argv)
    session = build(compose(a.overrides)).start()
    driver = chrome()
    try:
        canvas = open_page(driver, session.url)
        find_button(driver, "Reset (new initial state)")  # the GUI is up
        wait_frames(session, int(30 * a.seconds))
        dismiss_notifications(driver)
        if a.click:
            fx, fy = (float(v) for v in a.click.split(","))
            print(f"clicked canvas pixel {click_canvas(driver, canvas, fx, fy)}")
            wait_frames(session, int(30 * a.after))
            print("targets:", [(e.kind, e.value) for e in session.controls.events if e.kind == "target"] or "none")
        session.player.paused = True
        time.sleep(2.0)  # let the last pose and camera reach the page and render
        with atomic_path(a.out) as tmp:
            tmp.write_bytes(canvas.screenshot_as_png)
        f = session.player.last
        print(f"wrote {a.out}: frame {f.index}, pelvis {np.round(f.joints[0], 3).tolist()}, "
              f"lowest joint {f.joints[:, 1].min():.3f} m")
    finally:
        driver.quit()
        session.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
