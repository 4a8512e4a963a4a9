"""The demo's adaptor controls (docs/demo.md): an action selector with the CFG scale, or a target
set by a click on the floor; each conditions the next generated segments through the rollout's
``conditioner`` hook (:mod:`primal.models.adapt.conditioners`).

``primal demo adaptor=models/adapt/<method>_<control>/adaptor.pt`` loads the adaptor over the
demo's own checkpoint (its sha256 must be the adaptor's base) and picks the controls of its
control kind (``action`` or ``target``).
"""
from __future__ import annotations

import threading
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from primal.models.adapt.checkpoint import load_adaptor
from primal.models.adapt.conditioners import target_in_frame
from primal.models.adapt.guided import GuidedAdaptor


def floor_point(ray_origin, ray_direction) -> np.ndarray | None:
    """Where a scene ray meets the floor y = 0, as a scene point (3,), or None (parallel / upwards)."""
    o, d = np.asarray(ray_origin, np.float64), np.asarray(ray_direction, np.float64)
    if d[1] >= -1e-9:
        return None
    return o + (-o[1] / d[1]) * d


class AdaptorControls:
    """Shared parts: the adaptor over the rollout's base, its CFG scale, and the GUI folder."""

    control = ""

    def __init__(self, rollout: Any, cfg: Mapping) -> None:
        path = cfg.get("checkpoint")
        if not path:
            raise ValueError("the adaptor controls need adaptor_cfg.checkpoint (or adaptor=<adaptor.pt>)")
        device = next(rollout.model.parameters()).device
        self.adaptor, payload = load_adaptor(path, base_checkpoint=getattr(rollout, "checkpoint", None),
                                             map_location=str(device), runtime=rollout.runtime)
        if payload["control"] != self.control:
            raise ValueError(f"{path}: a {payload['control']} adaptor, not a {self.control} one")
        self.labels = list(payload["labels"])
        gamma = cfg.get("gamma")
        self.gamma = float(payload["config"].get("gamma", 1.0) if gamma is None else gamma)
        self._lock = threading.Lock()

    def add_gui(self, server: Any, controls: Any, page: Any) -> None:
        self.folder = server.gui.add_folder(f"Adaptor ({self.control})")
        with self.folder:
            self.cfg_slider = server.gui.add_slider("CFG scale", min=0.0, max=3.0, step=0.1, initial_value=self.gamma)
        self.cfg_slider.on_update(lambda _: self._set_gamma(controls))

    def _set_gamma(self, controls: Any) -> None:
        with self._lock:
            self.gamma = float(self.cfg_slider.value)
        controls.note("cfg_scale", self.gamma)


class ActionControls(AdaptorControls):
    """An action selector: every segment generated after a change performs the chosen action."""

    control = "action"

    def __init__(self, rollout: Any, cfg: Mapping) -> None:
        super().__init__(rollout, cfg)
        action = cfg.get("action") or (self.labels[0] if self.labels else None)
        if action not in self.labels:
            raise ValueError(f"unknown action {action!r}; the adaptor knows {self.labels}")
        self.label = self.labels.index(action)

    def add_gui(self, server: Any, controls: Any, page: Any) -> None:
        super().add_gui(server, controls, page)
        with self.folder:
            self.selector = server.gui.add_dropdown("Action", options=tuple(self.labels),
                                                    initial_value=self.labels[self.label])
        self.selector.on_update(lambda _: self.set_action(self.selector.value, controls))

    def set_action(self, name: str, controls: Any = None) -> None:
        with self._lock:
            self.label = self.labels.index(name)
        if controls is not None:
            controls.note("action", name)

    def conditioner(self, model: Any, frame: Any, segment_index: int) -> Any:
        with self._lock:
            label, gamma = self.label, self.gamma
        return GuidedAdaptor(self.adaptor, torch.tensor(label, device=frame.origin.device), gamma)


class TargetControls(AdaptorControls):
    """A world target on the floor, set by a click in the scene (re-expressed in every segment's frame)."""

    control = "target"

    def __init__(self, rollout: Any, cfg: Mapping) -> None:
        super().__init__(rollout, cfg)
        target = cfg.get("target")
        self.target = None if target is None else torch.tensor([float(v) for v in target])
        self.marker = None

    def add_gui(self, server: Any, controls: Any, page: Any) -> None:
        super().add_gui(server, controls, page)
        self.server, self.page = server, page
        server.scene.on_click()(lambda event: self.click(event.ray_origin, event.ray_direction, controls))

    def click(self, ray_origin, ray_direction, controls: Any = None) -> np.ndarray | None:
        """A click's ray -> the world target (x, z) where it meets the floor (the follow camera's
        shift of the world removed); None when the ray misses the floor."""
        p = floor_point(ray_origin, ray_direction)
        if p is None:
            return None
        world = p - np.asarray(getattr(self.page, "world_offset", np.zeros(3)), np.float64)
        self.set_target(world[[0, 2]], controls)
        return world[[0, 2]]

    def set_target(self, xz, controls: Any = None) -> None:
        with self._lock:
            self.target = torch.tensor(np.asarray(xz, np.float64), dtype=torch.float32)
        server = getattr(self, "server", None)
        if server is not None:  # a marker under /world: it moves with the world like the floor
            self.marker = server.scene.add_icosphere("/world/target", radius=0.12, color=(40, 110, 220),
                                                     position=(float(xz[0]), 0.12, float(xz[1])))
        if controls is not None:
            controls.note("target", [float(xz[0]), float(xz[1])])

    def conditioner(self, model: Any, frame: Any, segment_index: int) -> Any:
        with self._lock:
            target, gamma = self.target, self.gamma
        if target is None:
            return model  # no target yet: the base model moves on its own
        return GuidedAdaptor(self.adaptor, target_in_frame(target.to(frame.origin), frame), gamma)
