"""The browser libraries the project uses offline, fetched from the npm registry into .cache/web/node_modules/:
three.js (the glb test) and vega, vega-lite, vega-embed (the offline ``dvc plots`` page, :mod:`primal.plots`).

    python -m primal.web_libs      # setup.sh runs it; no npm needed

Each tarball is pinned (PACKAGES) and checked against the registry's sha512 before it is unpacked.
"""
from __future__ import annotations

import base64
import hashlib
import io
import shutil
import sys
import tarfile
import urllib.request
from pathlib import Path

PACKAGES = {  # name: (version, the registry's sha512)
    "three": ("0.171.0", "Y/lAXPaKZPcEdkKjh0JOAHVv8OOnv/NDJqm0wjfCzyQmfKxV7zvkwsnBgPBKTzJHToSOhRGQAGbPJObT59B/PQ=="),
    "vega": ("5.20.2", "qmH7aD9GGPpssVdxL1xgcdxTbQzyRUeRR16Os385ymvQhiwCYQNA6+eXUPAZDTVLfk0RXu6Jzj6kUE5jQ80EVw=="),
    "vega-lite": ("5.2.0", "Yxcg8MvYfxHcG6BbkaKT0oVCIMIcE19UvqIsEwBmyd/7h2nzW7oRnID81T8UrY7hpDrIr6wa2JADOT2dhGNErw=="),
    "vega-embed": ("6.18.2", "wcDyQPE4J5aiCDc3/suH5RQDvrKkjuLkhzUcbOLwEkNF8/+pp17tS0JghzEvAPNRg+5aG1/N2ydixq8Lk3dOlg=="),
}
MODULES = Path(__file__).resolve().parents[2] / ".cache" / "web" / "node_modules"


def fetch(name: str, version: str, sha512: str) -> None:
    dest = MODULES / name
    if (dest / "package.json").is_file() and f'"version": "{version}"' in (dest / "package.json").read_text():
        return
    url = f"https://registry.npmjs.org/{name}/-/{name}-{version}.tgz"
    data = urllib.request.urlopen(url, timeout=60).read()
    if base64.b64encode(hashlib.sha512(data).digest()).decode() != sha512:
        raise ValueError(f"{url}: sha512 mismatch, not unpacked")
    tmp = dest.with_name(name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        tar.extractall(tmp, filter="data")               # members under package/
    shutil.rmtree(dest, ignore_errors=True)
    (tmp / "package").rename(dest)
    shutil.rmtree(tmp)
    print(f"{name} {version} in {dest}")


def main() -> int:
    for name, (version, sha512) in PACKAGES.items():
        try:
            fetch(name, version, sha512)
        except (OSError, ValueError) as err:
            print(f"primal.web_libs: {name}: {err}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
