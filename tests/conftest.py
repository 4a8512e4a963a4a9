"""Shared test fixtures (keep this small: module-specific helpers live in their test files)."""
from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

from primal.body.models import MannequinBody

# tests/ -> repository root -> its parent, where the shared workspace (shared/data/mocap) lives
_DEFAULT_MOCAP = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mocap"


@pytest.fixture(scope="session")
def mocap_dir() -> Path:
    """Folder of real mocap fixtures (``$PRIMAL_MOCAP_DIR`` or ``../shared/data/mocap``); skips if absent."""
    path = Path(os.environ.get("PRIMAL_MOCAP_DIR", _DEFAULT_MOCAP))
    if not path.is_dir():
        pytest.skip(f"real mocap fixtures not found at {path} (set PRIMAL_MOCAP_DIR)")
    return path


@pytest.fixture(scope="session")
def body() -> MannequinBody:
    """The default (licence-free) body model, float32."""
    return MannequinBody()


@pytest.fixture(scope="session")
def body64() -> MannequinBody:
    """The default body model in float64, for tight round-trip tolerances."""
    return MannequinBody().double()


@pytest.fixture
def gen() -> torch.Generator:
    """A seeded torch generator, so every test draws the same random cases."""
    return torch.Generator().manual_seed(0)


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """Say how to run what the default marker expression (pyproject.toml: -m 'not slow') left out."""
    deselected = sum(1 for item in terminalreporter.stats.get("deselected", [])
                     if getattr(item, "get_closest_marker", lambda _: None)("slow"))
    if deselected and "not slow" in config.option.markexpr:
        terminalreporter.write_line(f"{deselected} slow test{'s' * (deselected != 1)} deselected (dvc repro, training, "
                                    "pipelines, browser): run them with `python -m pytest -m slow`")
