"""Atomic writes: an interrupted stage never leaves a half-written output."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary sibling path; on success rename it onto ``path`` (file or directory)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent)) / path.name
    try:
        yield tmp
        if path.is_dir() and not path.is_symlink():
            old = path.with_name(f".{path.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        shutil.rmtree(tmp.parent, ignore_errors=True)


def write_json(path: str | Path, obj: Any) -> None:
    """Write JSON atomically (sorted keys, 2-space indent)."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n")


def write_text(path: str | Path, text: str) -> None:
    """Write text atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def file_sha256(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of one file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def folder_sha256(path: str | Path) -> str:
    """Hex SHA-256 over a folder's files (relative names and contents, sorted by name)."""
    root, h = Path(path), hashlib.sha256()
    for f in sorted(p for p in root.rglob("*") if p.is_file()):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + file_sha256(f).encode())
    return h.hexdigest()


def load_weights(path: str | Path, error: type[Exception], what: str, *, mmap: bool = False) -> Any:
    """``torch.load`` of a file of tensors and plain values, never unpickling: a pickled object or an
    unreadable file raises ``error`` with one line naming the file once, the reason and what to do."""
    import pickle
    import re
    import zipfile

    import torch

    try:
        return torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
    except pickle.UnpicklingError as e:  # torch's message advises switching the check off: never quoted
        found = re.search(r"GLOBAL (\S+)", str(e))
        if found is None:  # no pickled object: bytes that are no torch file of plain values
            raise error(f"{path}: not a readable {what} (not a torch file of tensors and plain values)") from None
        raise error(f"{path}: refused: the {what} carries a pickled Python object ({found.group(1)}), which could "
                    "run code on loading; re-save its weights with primal (tensors and plain values only) or load it "
                    "only from a source you trust") from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError) as e:
        raise error(f"{path}: not a readable {what} ({type(e).__name__}: {' '.join(str(e).split())[:160]})") from None
