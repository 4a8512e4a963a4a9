"""``dvc plots show`` that renders offline: the same page, with vega, vega-lite and vega-embed inlined from
the project's copies (:mod:`primal.web_libs`) instead of loaded from a CDN.

    python -m primal.plots [OUT_DIR]     # -> OUT_DIR/index.html (default outputs/plots), from the repository root
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

from primal.web_libs import MODULES

SCRIPTS = ("vega/build/vega.min.js", "vega-lite/build/vega-lite.min.js", "vega-embed/build/vega-embed.min.js")
DEFAULT_OUT = Path("outputs/plots")


def template(modules: Path = MODULES) -> str:
    """An HTML template for ``dvc plots show --html-template`` with the chart libraries inlined."""
    missing = [s for s in SCRIPTS if not (modules / s).is_file()]
    if missing:
        raise FileNotFoundError(f"{modules}: {', '.join(missing)} missing (python -m primal.web_libs fetches them)")
    scripts = "\n".join(f"<script>{(modules / s).read_text()}</script>" for s in SCRIPTS)
    return ("<!DOCTYPE html>\n<html>\n<head>\n<meta charset=\"utf-8\">\n<title>DVC plots (offline)</title>\n"
            f"{scripts}\n</head>\n<body>\n{{plot_divs}}\n</body>\n</html>\n")


def show(out_dir: Path = DEFAULT_OUT, modules: Path = MODULES) -> Path:
    """Run ``dvc plots show`` with the offline template into ``out_dir``; return the page."""
    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "template.html"
        page.write_text(template(modules))
        subprocess.run(["dvc", "plots", "show", "--html-template", str(page), "-o", str(out_dir)], check=True,
                       stdout=subprocess.DEVNULL)
    return Path(out_dir) / "index.html"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        page = show(Path(argv[0]) if argv else DEFAULT_OUT)
    except (FileNotFoundError, subprocess.CalledProcessError) as err:
        print(f"primal.plots: error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {page} (renders with no network)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
