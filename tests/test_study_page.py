"""The study page in a real headless Chromium (selenium 4): it loads from disk, plays a pair, takes
every answer by clicking, downloads the answers, and `primal study score` turns them into BPR."""
from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from study_fakes import fake_motion, write_pair_video
from primal.study.scoring import load_set, score_answers
from primal.study.sets import StudyPair, build_study_set

CHROMIUM, DRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")
pytestmark = pytest.mark.skipif(not (CHROMIUM.exists() and DRIVER.exists()),
                                reason="Debian's chromium and chromedriver are not installed (/usr/bin/chromium)")
pytestmark = [pytestmark, pytest.mark.slow]  # a real headless Chromium: the slow suite


def _driver(download_dir: Path, width: int = 1100, height: int = 900):
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (extra `browser`)")
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    opts.binary_location = str(CHROMIUM)
    for arg in ("--headless=new", "--no-sandbox", "--autoplay-policy=no-user-gesture-required", "--use-gl=swiftshader",
                "--enable-unsafe-swiftshader", "--disable-dev-shm-usage", f"--window-size={width},{height}"):
        opts.add_argument(arg)
    opts.add_experimental_option("prefs", {"download.default_directory": str(download_dir),
                                           "download.prompt_for_download": False})
    return webdriver.Chrome(service=Service(str(DRIVER)), options=opts)


def _wait(predicate, timeout: float = 20.0, what: str = "condition"):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def study_set(tmp_path):
    pairs = [StudyPair(b, fake_motion(i), fake_motion(100 + i), {"subset": "SFU", "sequence": f"s{i}", "start": 0}, 0)
             for b in ("dip", "dart") for i in range(3)]
    key = build_study_set(pairs, tmp_path / "study" / "realism", tmp_path / "study" / "keys" / "realism.json",
                          "realism", "incontext_15f", seed=3, render_pair=write_pair_video, progress=False)
    return tmp_path / "study" / "realism", key


def test_page_plays_takes_every_answer_and_downloads_scoreable_answers(study_set, tmp_path):
    set_dir, key = study_set
    downloads = tmp_path / "downloads"
    downloads.mkdir()
    from selenium.webdriver.common.by import By

    driver = _driver(downloads)
    try:
        driver.get((set_dir / "index.html").as_uri())
        start = driver.find_element(By.ID, "start")
        _wait(start.is_enabled, what="the page to read manifest.js")
        assert driver.find_element(By.ID, "pair-count").text == "6"
        driver.find_element(By.ID, "participant").clear()
        driver.find_element(By.ID, "participant").send_keys("tester-1")
        start.click()
        expected_prefer = {"dip": 0, "dart": 0}
        for i in range(6):
            _wait(lambda: driver.find_element(By.ID, "choose-A").is_enabled(), what=f"pair {i + 1} to load")
            src = driver.execute_script("return document.getElementById('video').currentSrc")
            pid = Path(src).stem
            # the video really plays: it has frames and its clock advances (or it ends)
            _wait(lambda: driver.execute_script(
                "var v = document.getElementById('video'); return v.readyState >= 2 && (v.currentTime > 0 || v.ended)"),
                what=f"video {pid} to play")
            assert driver.find_element(By.ID, "progress-text").text == f"Pair {i + 1} of 6"
            # answer: always the left side (A); the baseline is preferred where it is A
            k = key["pairs"][pid]
            expected_prefer[k["baseline"]] += int(k["A"] == k["baseline"])
            driver.find_element(By.ID, "choose-A").click()
        _wait(lambda: driver.find_element(By.ID, "done").is_displayed(), what="the end screen")
        assert driver.find_element(By.ID, "answered").text == "6"
        driver.find_element(By.ID, "download").click()
        files = _wait(lambda: [p for p in downloads.glob("*.json")], what="the answers download")
    finally:
        driver.quit()
    answers = json.loads(files[0].read_text())
    assert answers["participant"] == "tester-1" and answers["page_version"] == "1"
    assert sorted(a["pair"] for a in answers["answers"]) == sorted(key["pairs"])
    assert all(a["choice"] == "A" and a["response_ms"] >= 0 for a in answers["answers"])

    # the CLI scores the downloaded file into the expected BPR
    from primal.study.cli import main

    out = tmp_path / "bpr.json"
    assert main(["score", str(downloads), "--set", str(set_dir), "--out", str(out)]) == 0
    scores = json.loads(out.read_text())["realism"]
    assert scores["participants"] == 1 and scores["answers"] == 6
    for b, k in expected_prefer.items():
        assert scores["baselines"][b]["prefer_baseline"] == k
        assert scores["baselines"][b]["bpr"] == pytest.approx(k / 3)
    assert score_answers(files, [load_set(set_dir)])["realism"]["baselines"] == scores["baselines"]


def test_page_works_over_http_server_and_screenshot(study_set, tmp_path):
    """Served by `python -m http.server --bind 127.0.0.1`; a screenshot of a pair (as reports/study/page.png)."""
    import socket
    import subprocess
    import sys

    set_dir, _ = study_set
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = subprocess.Popen([sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1"], cwd=set_dir,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    from selenium.webdriver.common.by import By

    driver = _driver(tmp_path)
    try:
        def page_up():
            try:
                driver.get(f"http://127.0.0.1:{port}/index.html")
                return driver.find_element(By.ID, "start").is_enabled()
            except Exception:
                return False
        _wait(page_up, what="the http server")
        driver.find_element(By.ID, "start").click()
        _wait(lambda: driver.find_element(By.ID, "choose-B").is_enabled(), what="the first pair over http")
        assert driver.find_element(By.ID, "progress-text").text == "Pair 1 of 6"
        shot = tmp_path / "page.png"
        driver.save_screenshot(str(shot))
        assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 1000
    finally:
        driver.quit()
        server.terminate()
        server.wait(timeout=10)
