"""``python -m primal.plots``: ``dvc plots show`` with the chart libraries inlined renders every chart in a
headless Chromium that cannot reach the network."""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from browser import chromium, needs_chromium
from primal.plots import SCRIPTS, template
from primal.web_libs import MODULES

ROOT = Path(__file__).resolve().parents[1]
HAVE_LIBS = all((MODULES / s).is_file() for s in SCRIPTS)


def test_the_template_inlines_the_libraries_and_keeps_the_placeholder(tmp_path):
    if not HAVE_LIBS:
        pytest.skip("vega is not in .cache/web: python -m primal.web_libs")
    page = template()
    assert page.count("<script>") == 3 and "{plot_divs}" in page and "cdn.jsdelivr" not in page
    with pytest.raises(FileNotFoundError, match="python -m primal.web_libs"):
        template(tmp_path)


@pytest.mark.slow
@needs_chromium
@pytest.mark.skipif(not HAVE_LIBS, reason="vega is not in .cache/web: python -m primal.web_libs")
def test_the_plots_page_renders_every_chart_with_no_network(tmp_path):
    out = subprocess.run([sys.executable, "-m", "primal.plots", str(tmp_path / "plots")], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    page = tmp_path / "plots" / "index.html"
    html = page.read_text()
    charts = html.count("vegaEmbed(")
    assert charts >= 8 and "cdn.jsdelivr" not in html and "<script src=" not in html   # a loss curve per pretraining
    driver = chromium("--host-resolver-rules=MAP * ~NOTFOUND")   # no host resolves: no network
    try:
        driver.get(page.as_uri())
        count = "return document.querySelectorAll('.vega-embed canvas, .vega-embed svg.marks').length;"
        end, drawn = time.monotonic() + 60, 0
        while drawn < charts and time.monotonic() < end:
            drawn = driver.execute_script(count)
            time.sleep(0.3)
        errors = [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    finally:
        driver.quit()
    assert drawn == charts, (drawn, charts, errors)
