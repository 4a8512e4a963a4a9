"""Extension point for adaptor-driven controls (a target clicked on the floor, an action selector).

The demo itself has no adaptor controls: a :class:`DemoExtension` adds them. It builds its own GUI
widgets / scene callbacks (``viser`` server, :class:`~primal.demo.controls.Controls` to log its
events through :meth:`Controls.note`) and conditions the model per segment through the rollout's
``conditioner(model, frame, segment_index) -> model`` hook (e.g. a world target re-expressed in
the segment's canonical frame). ``primal demo adaptor=<adaptor.pt>`` takes the extension of the
adaptor file's control kind (``adaptor=KIND`` names one directly) from :data:`EXTENSIONS`
(``"module:factory"``; the factory takes the loaded rollout and the ``adaptor_cfg`` mapping).
"""
from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any, Protocol


class DemoExtension(Protocol):
    def add_gui(self, server: Any, controls: Any, page: Any) -> None:
        """Add widgets / scene callbacks (called once, after the demo's own GUI); ``page`` is the
        :class:`~primal.demo.scene.DemoPage` (its ``world_offset`` maps clicked points back to the world)."""

    def conditioner(self, model: Any, frame: Any, segment_index: int) -> Any:
        """The model to sample segment ``segment_index`` with (the rollout's ``conditioner``)."""


# control kind -> "module:factory"; factory(rollout, adaptor_cfg) -> DemoExtension
EXTENSIONS: dict[str, str] = {
    "action": "primal.demo.adaptor_controls:ActionControls",
    "target": "primal.demo.adaptor_controls:TargetControls",
}


def load_extension(kind: str, rollout: Any, cfg: Mapping | None = None) -> DemoExtension:
    """The registered extension for adaptor ``kind`` (ValueError naming the known ones)."""
    if kind not in EXTENSIONS:
        known = ", ".join(sorted(EXTENSIONS)) or "none yet"
        raise ValueError(f"no demo controls registered for adaptor {kind!r} (known: {known}; "
                         "register one in primal.demo.extensions.EXTENSIONS)")
    module, func = EXTENSIONS[kind].split(":")
    factory: Callable = getattr(importlib.import_module(module), func)
    return factory(rollout, dict(cfg or {}))
