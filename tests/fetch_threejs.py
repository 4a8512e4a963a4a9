"""Fetch three.js from the npm registry into .cache/web/node_modules/three (what the glb test loads in Chromium).

    python tests/fetch_threejs.py      # setup.sh runs it; no npm needed

The tarball is pinned (VERSION) and checked against the registry's sha512 before it is unpacked.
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

VERSION = "0.171.0"
URL = f"https://registry.npmjs.org/three/-/three-{VERSION}.tgz"
SHA512 = "Y/lAXPaKZPcEdkKjh0JOAHVv8OOnv/NDJqm0wjfCzyQmfKxV7zvkwsnBgPBKTzJHToSOhRGQAGbPJObT59B/PQ=="
DEST = Path(__file__).resolve().parents[1] / ".cache" / "web" / "node_modules" / "three"


def main() -> int:
    if (DEST / "package.json").is_file() and f'"version": "{VERSION}"' in (DEST / "package.json").read_text():
        return 0
    data = urllib.request.urlopen(URL, timeout=60).read()
    if base64.b64encode(hashlib.sha512(data).digest()).decode() != SHA512:
        print(f"fetch_threejs: {URL}: sha512 mismatch, not unpacked", file=sys.stderr)
        return 1
    tmp = DEST.with_name("three.partial")
    shutil.rmtree(tmp, ignore_errors=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        tar.extractall(tmp, filter="data")               # members under package/
    shutil.rmtree(DEST, ignore_errors=True)
    (tmp / "package").rename(DEST)
    shutil.rmtree(tmp)
    print(f"three.js {VERSION} in {DEST}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
