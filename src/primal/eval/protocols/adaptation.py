"""The adaptation protocols as conditions of the common run loop: actions (Tab. 3) and target reaching.

- :func:`run_action`: every (asked action, initial state) pair, the labels in the outer loop;
  initial states are chunks of the labelled TEST clips. Besides ASR / ANCR / ARD, R-precision:
  the action classifier's top-1 (:mod:`primal.eval.action_classifier`) on each generated sequence
  against the asked action; the ground truth is the test chunks against their own labels.
- :func:`run_target`: every (direction, distance, initial state); the world target is the
  initial pelvis plus ``distance`` along ``direction`` (degrees relative to the initial facing,
  as CBG's: 0 = forward, 90 = the body's left). Target error = the closest the pelvis comes to it
  (SPEC: min over frames of ``|pelvis_xz(t) - pelvis_xz(0) - offset|``), ``reached`` = within
  ``success_radius``, ``final_distance`` at the last frame. Real motion has no target: the ground
  truth's target errors are not defined (None).

A model is an :class:`EvalModel` whose ``control`` binds its adaptor to the per-sequence controls
(:func:`load_adapted_models`); the unadapted base model (``control=None``) runs the same
conditions without them, as the reference row.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch

from primal.data.initial_states import InitialStates
from primal.diffusion.settings import SamplerSettings, sampler_settings
from primal.eval.metrics import MetricConfig
from primal.eval.protocols.results import ProtocolResult, check_models
from primal.eval.protocols.runs import Condition, ProtocolRun, cbg_goals, run, state_info
from primal.eval.protocols.scoring import finite_means_by_group, target_errors
from primal.eval.protocols.settings import ActionSettings, EvalModel, TargetSettings, random_betas

TARGET_METRICS = ("target_error", "final_distance", "reached")
BASE_ROW = "base"


def adaptor_path(adaptor_dir: str | Path, method: str, control: str) -> Path:
    """Where the ``method`` adaptor of ``control`` lives: ``<adaptor_dir>/<method>_<control>/adaptor.pt``."""
    return Path(adaptor_dir) / f"{method}_{control}" / "adaptor.pt"


def load_adapted_models(methods: Sequence[str], control: str, adaptor_dir: str | Path, base_checkpoint: str | Path,
                        device: str = "cpu", num_steps: int | None = None, spacing: str | None = None,
                        gamma: float = ActionSettings.gamma, base_row: bool = True,
                        sampler: SamplerSettings | Mapping | None = None, runtime: str = "torch",
                        ) -> tuple[list[EvalModel], dict[str, str], list[str]]:
    """(models, skipped {name: why}, labels): one row per adaptor found (its sha256-checked base's
    rollout, sampled as ``sampler`` with ``num_steps`` / ``spacing`` when given, the adaptor bound
    per sequence with CFG scale ``gamma``), then the base model itself when ``base_row``.
    ``labels``: the action adaptors' labels (they must agree). ``runtime``: what runs the base and
    the adaptors (torch | onnx | onnx-int8)."""
    from primal.models.adapt.checkpoint import load_adaptor
    from primal.models.adapt.conditioners import row_conditioner
    from primal.rollout.factory import load_generator

    settings = sampler_settings(sampler, num_steps=num_steps, spacing=spacing)
    rollout = load_generator(str(base_checkpoint), device, settings, ema=True, runtime=runtime)
    models, skipped, labels = [], {}, None
    for method in methods:
        path = adaptor_path(adaptor_dir, method, control)
        if not path.is_file():
            skipped[method] = f"{path} not found (train it with `dvc repro adapt@{method}_{control}`)"
            continue
        adaptor, payload = load_adaptor(path, base_checkpoint=base_checkpoint, map_location=device, runtime=runtime)
        if payload["control"] != control:
            raise ValueError(f"{path}: a {payload['control']} adaptor, not a {control} one")
        if control == "action":
            if labels is not None and list(payload["labels"]) != labels:
                raise ValueError(f"{path}: labels {payload['labels']} differ from the other adaptors' {labels}")
            labels = list(payload["labels"])
        models.append(EvalModel(method, rollout, str(path), row_conditioner(adaptor, control, gamma)))
    if base_row:
        models.append(EvalModel(BASE_ROW, rollout, str(base_checkpoint)))
    return models, skipped, labels or []


def run_action(models: Sequence[EvalModel], states: InitialStates, settings: ActionSettings, cfg: MetricConfig,
               classifier, labels: Sequence[str], pose_distance=None,
               skipped: Mapping[str, str] | None = None) -> ProtocolResult:
    """Tab. 3 (see the module docstring); ``classifier``: an :class:`ActionClassifier` over ``labels``."""
    from primal.eval.action_classifier import r_precision

    check_models(models, states, settings)
    labels = list(labels)
    unknown = sorted(set(states.subsets) - set(labels))
    if unknown:
        raise ValueError(f"initial states of labels {unknown} that the adaptors do not know ({labels})")
    n, k = len(states), len(labels)
    asked = np.repeat(np.arange(k), n)
    st = np.tile(np.arange(n), k)
    own = np.array([labels.index(s) for s in states.subsets])
    names = [labels[i] for i in asked]
    spec = ProtocolRun(
        conditions=[Condition(st, control=lambda pos: torch.as_tensor(asked[pos]))],
        info={"action": names, **state_info(states, st)}, groups={"action": names},
        gt_info={"action": list(states.subsets), **state_info(states)},
        gt_summary=lambda vals, frames: {**finite_means_by_group(vals, {"action": states.subsets}),
                                         "num_frames": frames},
        header={"labels": labels, "gamma": settings.gamma},
        scores=lambda j: {"r_precision": r_precision(classifier, j, asked)},
        gt_scores=lambda j: {"r_precision": r_precision(classifier, j, own)})
    betas = random_betas(n, settings.num_betas, settings.betas_std, settings.seed)
    return run(spec, models, states, settings, cfg, betas, pose_distance, skipped)


def target_goals(states: InitialStates, directions_deg: Sequence[float],
                 distances: Sequence[float]) -> dict[str, np.ndarray]:
    """The target conditions, direction-major then distance then state: :func:`cbg_goals`' rows with
    ``offset`` (x, z) = distance x direction and the world ``target`` = initial pelvis + offset."""
    g = cbg_goals(states, directions_deg, distances)
    offset, distance = g.pop("velocity"), g.pop("speed")
    start = states.joints[g["state"], 0, 0][:, [0, 2]].astype(np.float64)
    return {**g, "distance": distance, "offset": offset, "target": start + offset}


def run_target(models: Sequence[EvalModel], states: InitialStates, settings: TargetSettings, cfg: MetricConfig,
               pose_distance=None, skipped: Mapping[str, str] | None = None) -> ProtocolResult:
    """Target reaching (see the module docstring); groups by distance and direction."""
    check_models(models, states, settings)
    n = len(states)
    goals = target_goals(states, settings.directions_deg, settings.distances)
    st, target = goals["state"], goals["target"]
    groups = {"distance": [f"{d:g}" for d in goals["distance"]],
              "direction": [f"{d:g}" for d in goals["direction_deg"]]}
    spec = ProtocolRun(
        conditions=[Condition(st, control=lambda pos: torch.from_numpy(target[pos]).float())],
        info={"direction_deg": goals["direction_deg"].tolist(), "distance": goals["distance"].tolist(),
              **state_info(states, st)}, groups=groups,
        gt_info={"direction_deg": [None] * n, "distance": [None] * n, **state_info(states)},
        gt_summary=lambda vals, frames: {**finite_means_by_group(vals), **{k: None for k in TARGET_METRICS},
                                         "num_frames": frames,
                                         "note": "real motion has no target: target errors are not defined"},
        header={"conditions": {"directions_deg": list(settings.directions_deg),
                               "distances": list(settings.distances), "relative_to": "initial facing",
                               "success_radius": settings.success_radius}, "gamma": settings.gamma},
        scores=lambda j: target_errors(j, target, cfg, settings.success_radius))
    betas = random_betas(n, settings.num_betas, settings.betas_std, settings.seed)
    return run(spec, models, states, settings, cfg, betas, pose_distance, skipped)
