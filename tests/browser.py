"""A real headless Chromium for the page tests: Debian's chromium and chromedriver through selenium."""
from __future__ import annotations

from pathlib import Path

import pytest

CHROMIUM, DRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")
needs_chromium = pytest.mark.skipif(not (CHROMIUM.exists() and DRIVER.exists()),
                                    reason="Debian's chromium and chromedriver are not installed (/usr/bin/chromium)")


def chromium(*args: str, width: int = 1200, height: int = 900):
    """A headless Chromium driver with WebGL (swiftshader) and these extra arguments."""
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (extra `browser`)")
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    opts.binary_location = str(CHROMIUM)
    for arg in ("--headless=new", "--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
                "--disable-dev-shm-usage", f"--window-size={width},{height}", *args):
        opts.add_argument(arg)
    return webdriver.Chrome(service=Service(str(DRIVER)), options=opts)
