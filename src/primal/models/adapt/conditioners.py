"""Per-segment controls for ``Rollout.segments(conditioner=...)`` (docs/adaptation.md).

A conditioner is called once per segment as ``conditioner(model, frame, segment_index)`` and
returns the model the sampler runs for that segment: here the adaptor bound to that segment's
control (:class:`~primal.models.adapt.guided.GuidedAdaptor`, with classifier-free guidance).

- :class:`TargetConditioner`: a FIXED world target (x, z) per sequence, re-expressed in each
  segment's canonical frame (origin = the seed's pelvis, z = its facing): y = R_c^T (p - t_c),
  horizontal part, the same quantity the target adaptor is trained on (the window's last pelvis
  XZ in the window's frame).
- :class:`ActionConditioner`: an action label, or a schedule over time
  ``[{frame: 0, action: walk}, {frame: 90, action: punch}]``: each segment takes the action in
  force at its first frame.
- :class:`LabelConditioner`: one fixed action per sequence (the evaluation protocols;
  :func:`row_conditioner` picks it or the target one from the adaptor's control).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch

from primal.models.adapt.guided import GuidedAdaptor
from primal.motion import canonical as cn


def target_in_frame(target_xz: torch.Tensor, frame: cn.Frame) -> torch.Tensor:
    """World target (B, 2) or (2,) as (x, z) -> canonical XZ (B, 2) in ``frame`` (rot (B, 3, 3))."""
    o = frame.origin  # (B, 3)
    t = torch.as_tensor(target_xz, dtype=o.dtype, device=o.device).expand(o.shape[0], 2)
    offset = torch.stack([t[:, 0] - o[:, 0], torch.zeros_like(t[:, 0]), t[:, 1] - o[:, 2]], dim=-1)
    return cn.vectors_to_canonical(offset, frame)[:, [0, 2]]


class TargetConditioner:
    """Drive ``adaptor`` (a target adaptor) towards fixed world targets (B, 2) or one (2,) for all."""

    def __init__(self, adaptor, target_xz, gamma: float = 1.0):
        self.adaptor, self.gamma = adaptor, gamma
        self.target = torch.as_tensor(target_xz, dtype=torch.float32)
        if self.target.shape[-1] != 2 or self.target.dim() > 2:
            raise ValueError(f"target must be world (x, z): shape (2,) or (B, 2), got {tuple(self.target.shape)}")

    def __call__(self, model, frame: cn.Frame, index: int) -> GuidedAdaptor:
        return GuidedAdaptor(self.adaptor, target_in_frame(self.target, frame), self.gamma)


class LabelConditioner:
    """Drive ``adaptor`` (an action adaptor) with a fixed action per sequence: label indices (B,)."""

    def __init__(self, adaptor, labels, gamma: float = 1.0):
        self.adaptor, self.gamma = adaptor, gamma
        self.labels = torch.as_tensor(labels, dtype=torch.long)
        if self.labels.dim() != 1:
            raise ValueError(f"labels must be one index per sequence (B,), got shape {tuple(self.labels.shape)}")

    def __call__(self, model, frame: cn.Frame, index: int) -> GuidedAdaptor:
        return GuidedAdaptor(self.adaptor, self.labels.to(frame.origin.device), self.gamma)


def row_conditioner(adaptor, control: str, gamma: float = 1.0):
    """Per-sequence controls -> conditioner, for evaluation: label indices (B,) for an action
    adaptor, world targets (B, 2) for a target adaptor."""
    if control == "action":
        return lambda labels: LabelConditioner(adaptor, labels, gamma)
    if control == "target":
        return lambda targets: TargetConditioner(adaptor, targets, gamma)
    raise ValueError(f"unknown control {control!r}; known: action, target")


def parse_schedule(schedule, labels: Sequence[str]) -> list[tuple[int, int]]:
    """An action name, or a list of ``{frame, action}`` -> sorted [(frame, label index)] from frame 0."""
    if isinstance(schedule, str):
        schedule = [{"frame": 0, "action": schedule}]
    out = []
    for item in schedule:
        if not isinstance(item, Mapping) or set(item) != {"frame", "action"}:
            raise ValueError(f"action schedule entries are {{frame: int, action: name}}, got {item!r}")
        if item["action"] not in labels:
            raise ValueError(f"unknown action {item['action']!r}; the adaptor knows {list(labels)}")
        frame = int(item["frame"])
        if frame < 0:
            raise ValueError(f"action schedule frame must be >= 0, got {frame}")
        out.append((frame, list(labels).index(item["action"])))
    out.sort()
    if not out or out[0][0] != 0:
        raise ValueError("the action schedule must start at frame 0")
    return out


class ActionConditioner:
    """Drive ``adaptor`` (an action adaptor) through an action schedule (see :func:`parse_schedule`)."""

    def __init__(self, adaptor, schedule, labels: Sequence[str], gamma: float = 1.0, frames_per_segment: int = 14):
        self.adaptor, self.gamma, self.frames_per_segment = adaptor, gamma, frames_per_segment
        self.schedule = parse_schedule(schedule, labels)

    def label_at(self, frame: int) -> int:
        return [label for start, label in self.schedule if start <= frame][-1]

    def __call__(self, model, frame: cn.Frame, index: int) -> GuidedAdaptor:
        label = self.label_at(index * self.frames_per_segment)
        return GuidedAdaptor(self.adaptor, torch.tensor(label, device=frame.origin.device), self.gamma)


def adaptor_conditioner(adaptor, payload: Mapping, action=None, target=None, gamma: float | None = None,
                        frames_per_segment: int = 14):
    """The conditioner of a loaded adaptor (:func:`~primal.models.adapt.checkpoint.load_adaptor`'s
    ``(adaptor, payload)``): an action adaptor takes ``action`` (a label or a schedule; default its
    first label), a target adaptor the world ``target`` (x, z). ``gamma``: the CFG scale (default:
    the adaptor's own, else 1)."""
    gamma = float(payload.get("config", {}).get("gamma", 1.0) if gamma is None else gamma)
    if payload["control"] == "action":
        if target is not None:
            raise ValueError("an action adaptor takes action=..., not target=...")
        labels = list(payload["labels"])
        return ActionConditioner(adaptor, labels[0] if action is None else action, labels, gamma, frames_per_segment)
    if action is not None:
        raise ValueError("a target adaptor takes target=[x, z], not action=...")
    if target is None:
        raise ValueError("a target adaptor needs target=[x, z] (a world point on the floor)")
    return TargetConditioner(adaptor, [float(v) for v in target], gamma)
