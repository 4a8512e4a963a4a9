"""The three protocols as conditions of one run loop: realism (Tab. 1), impulses (Tab. 2), CBG.

A protocol is a :class:`ProtocolRun`: the batches of conditions every model rolls out (initial
state indices, with an impulse or a guidance target), how the generated rows are labelled and
grouped, and what it adds to the common scores and metrics. :func:`run` rolls every model out
through its conditions with one noise generator per model (re-seeded, so a model's numbers do not
depend on which other models run), scores the results and the real chunks (ground truth) alike.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from primal.data.initial_states import InitialStates
from primal.eval.metrics import MetricConfig, facing_directions
from primal.eval.protocols.generation import Generated, generate_batched, ground_truth, noise_generator
from primal.eval.protocols.results import ProtocolResult, check_models, metrics_header, model_info, result_rows
from primal.eval.protocols.scoring import (control_errors, finite_mean, finite_means_by_group, score_realism,
                                           speed_by_goal, traces)
from primal.eval.protocols.settings import (CbgSettings, EvalModel, ImpulsesSettings, ProtocolSettings, RealismSettings,
                                            random_betas)

GROUND_TRUTH = "ground_truth"
CONTROL_METRICS = ("velocity_error", "facing_error_deg")


@dataclass
class Condition:
    """One batch of rollouts: initial state ``index`` per sequence, an impulse, a guidance or a
    control factory (positions in ``index`` -> their guidance target / adaptor controls)."""

    index: np.ndarray
    impulse: Any = None
    guidance: Callable[[np.ndarray], Any] | None = None
    control: Callable[[np.ndarray], Any] | None = None


Scores = Callable[[torch.Tensor], dict[str, np.ndarray]]  # generated joints (B, T, J, 3) -> per-sequence values


def no_scores(joints: torch.Tensor) -> dict[str, np.ndarray]:
    return {}


@dataclass
class ProtocolRun:
    """What makes a protocol: its conditions, labels and additions to the common scoring."""

    conditions: list[Condition]
    info: dict[str, list]                       # per generated sequence, in condition order
    groups: dict[str, list] | None              # summary groups of the generated rows
    gt_info: dict[str, list]                    # per real chunk
    gt_summary: Callable[[dict[str, np.ndarray], int], dict[str, Any]]
    header: dict[str, Any] = field(default_factory=dict)
    variant: str | None = None                  # the rows' "variant" column (CBG: guided / unguided / real)
    gt_variant: str | None = None
    scores: Scores = no_scores
    gt_scores: Scores = no_scores
    curves: Scores = no_scores
    tolerant: bool = False                      # unsupported / diverged models are reported, not fatal
    reference: Callable[[EvalModel, dict, list], None] | None = None  # after each model (CBG: unguided)


def _rollouts(model: EvalModel, states: InitialStates, conditions: Sequence[Condition], betas: torch.Tensor,
              settings: ProtocolSettings) -> Generated:
    g = noise_generator(settings)
    gens = [generate_batched(model, states, c.index, betas, settings.num_frames, settings, g, impulse=c.impulse,
                             guidance=c.guidance, control=c.control) for c in conditions]
    if len(gens) == 1:
        return gens[0]
    return Generated(*(torch.cat([getattr(x, k) for x in gens]) for k in ("joints", "rotations", "transl")),
                     sum(x.seconds for x in gens))


def run(spec: ProtocolRun, models: Sequence[EvalModel], states: InitialStates, settings: ProtocolSettings,
        cfg: MetricConfig, betas: torch.Tensor, pose_distance=None,
        skipped: Mapping[str, str] | None = None) -> ProtocolResult:
    """Roll out and score every model through ``spec``'s conditions, then the ground truth."""
    from primal.rollout.generator import RolloutError

    t = settings.num_frames
    metrics = {**metrics_header(settings, states, cfg, pose_distance, models, skipped), **spec.header}
    rows, curves = [], {}
    n_rows = sum(len(c.index) for c in spec.conditions)
    for m in models:
        try:
            gen = _rollouts(m, states, spec.conditions, betas, settings)
        except NotImplementedError as err:  # e.g. the DART-style baseline: latent diffusion, no CBG
            if not spec.tolerant:
                raise
            metrics["unsupported"][m.name] = str(err)
            continue
        except RolloutError as err:  # guidance too strong for this checkpoint: reported, not fatal
            if not spec.tolerant:
                raise
            metrics["diverged"][m.name] = str(err)
            gen = None
        if gen is not None:
            vals = {**score_realism(gen.joints, gen.poses, cfg, pose_distance), **spec.scores(gen.joints)}
            metrics["models"][m.name] = {**finite_means_by_group(vals, spec.groups), **model_info(m, gen, n_rows, t)}
            rows += result_rows(m.name, spec.info, vals, spec.variant)
            curves[m.name] = {**traces(gen.joints, cfg), **spec.curves(gen.joints)}
        if spec.reference is not None:
            spec.reference(m, metrics, rows)
    gj, gp = ground_truth(states, t, settings.gt_floor)
    vals = {**score_realism(gj, gp, cfg, pose_distance), **spec.gt_scores(gj)}
    metrics[GROUND_TRUTH] = spec.gt_summary(vals, int(gj.shape[1]))
    rows += result_rows(GROUND_TRUTH, spec.gt_info, vals, spec.gt_variant)
    curves[GROUND_TRUTH] = traces(gj, cfg)
    return ProtocolResult(metrics, rows, curves)


def state_info(states: InitialStates, index: Sequence[int] | None = None) -> dict[str, list]:
    idx = range(len(states)) if index is None else index
    return {"subset": [states.subsets[i] for i in idx], "sequence": [states.names[i] for i in idx],
            "start": [states.starts[i] for i in idx]}


def run_realism(models: Sequence[EvalModel], states: InitialStates, settings: RealismSettings,
                cfg: MetricConfig, pose_distance=None, skipped: Mapping[str, str] | None = None,
                scores: Scores = no_scores) -> ProtocolResult:
    """Tab. 1: every initial state, random betas, ``num_frames`` frames; groups by subset.
    ``scores``: further per-sequence values of the generated motion (diagnostics)."""
    check_models(models, states, settings)
    n = len(states)
    groups = {"subset": states.subsets}
    spec = ProtocolRun(conditions=[Condition(np.arange(n))], info=state_info(states), groups=groups,
                       gt_info=state_info(states),
                       gt_summary=lambda vals, frames: {**finite_means_by_group(vals, groups), "num_frames": frames}, scores=scores)
    betas = random_betas(n, settings.num_betas, settings.betas_std, settings.seed)
    return run(spec, models, states, settings, cfg, betas, pose_distance, skipped)


def run_impulses(models: Sequence[EvalModel], states: InitialStates, settings: ImpulsesSettings,
                 cfg: MetricConfig, impulses: Mapping[str, Any], pose_distance=None,
                 skipped: Mapping[str, str] | None = None, scores: Scores = no_scores) -> ProtocolResult:
    """Tab. 2: every (impulse, initial state) pair, ``num_frames`` frames; groups by impulse.
    One batch per impulse (the same impulse for every sequence of a ``generate`` call);
    ``scores`` as :func:`run_realism`'s."""
    check_models(models, states, settings)
    names = list(settings.impulse_names) or list(impulses)
    missing = [k for k in names if k not in impulses]
    if missing:
        raise ValueError(f"unknown impulses {missing}; defined: {sorted(impulses)}")
    n = len(states)
    labels = [k for k in names for _ in range(n)]
    base = state_info(states)
    spec = ProtocolRun(conditions=[Condition(np.arange(n), impulse=impulses[k]) for k in names],
                       info={"impulse": labels, **{k: v * len(names) for k, v in base.items()}},
                       groups={"impulse": labels}, gt_info={"impulse": ["none"] * n, **base},
                       gt_summary=lambda vals, frames: {**finite_means_by_group(vals), "num_frames": frames},
                       header={"impulses": names}, scores=scores)
    betas = random_betas(n, settings.num_betas, settings.betas_std, settings.seed)
    return run(spec, models, states, settings, cfg, betas, pose_distance, skipped)


def initial_facing(states: InitialStates) -> np.ndarray:
    """(N, 2) unit ground facing (x, z) of frame 0 of every chunk, from the hips."""
    return facing_directions(torch.from_numpy(states.joints[:, :1].astype(np.float64)))[:, 0].numpy()


def cbg_goals(states: InitialStates, directions_deg: Sequence[float], speeds: Sequence[float]) -> dict[str, np.ndarray]:
    """The CBG conditions, direction-major then speed then state: for each row the state index,
    direction (deg), speed (m/s), the unit world ground direction (x, z) and the goal velocity (x, z)."""
    face = initial_facing(states)                                          # (N, 2)
    n = len(states)
    st, dd, ss = [], [], []
    for d in directions_deg:
        for s in speeds:
            st.append(np.arange(n))
            dd.append(np.full(n, float(d)))
            ss.append(np.full(n, float(s)))
    st, dd, ss = np.concatenate(st), np.concatenate(dd), np.concatenate(ss)
    a = np.deg2rad(dd)
    fx, fz = face[st, 0], face[st, 1]
    # rotation about +Y by a: (x, z) -> (x cos a + z sin a, -x sin a + z cos a); forward z -> left x at 90
    direction = np.stack([fx * np.cos(a) + fz * np.sin(a), -fx * np.sin(a) + fz * np.cos(a)], -1)
    return {"state": st, "direction_deg": dd, "speed": ss, "direction": direction,
            "velocity": direction * ss[:, None]}


def run_cbg(models: Sequence[EvalModel], states: InitialStates, settings: CbgSettings, cfg: MetricConfig,
            pose_distance=None, skipped: Mapping[str, str] | None = None) -> ProtocolResult:
    """CBG: every (direction, speed, initial state), ``num_frames`` frames, errors from
    ``cfg.control_start_frame``; groups by speed and direction. With ``unguided_reference`` each
    model also rolls out every state once without guidance, scored against all the goals. A model
    whose generator raises ``NotImplementedError`` for guidance is listed under ``unsupported``, one
    whose guided rollout runs away (``RolloutError``) under ``diverged``, with the error."""
    from primal.rollout.guidance import GuidanceTarget

    check_models(models, states, settings)
    if settings.num_frames < cfg.control_start_frame + 2:
        raise ValueError(f"cbg needs num_frames >= control_start_frame + 2 = {cfg.control_start_frame + 2}, "
                         f"got {settings.num_frames}")
    n, t = len(states), settings.num_frames
    betas = random_betas(n, settings.num_betas, settings.betas_std, settings.seed)
    goals = cbg_goals(states, settings.directions_deg, settings.speeds)
    st = goals["state"]
    vel3 = np.stack([goals["velocity"][:, 0], np.zeros(len(st)), goals["velocity"][:, 1]], -1)
    dir3 = np.stack([goals["direction"][:, 0], np.zeros(len(st)), goals["direction"][:, 1]], -1)
    dev = torch.device(settings.device)
    how = settings.guidance

    def guidance(rows: np.ndarray) -> GuidanceTarget:
        return GuidanceTarget.of(how, velocity=torch.from_numpy(vel3[rows]).float().to(dev),
                                 facing=torch.from_numpy(dir3[rows]).float().to(dev) if settings.facing else None)

    groups = {"speed": [f"{s:g}" for s in goals["speed"]], "direction": [f"{d:g}" for d in goals["direction_deg"]]}
    info = {"direction_deg": goals["direction_deg"].tolist(), "speed": goals["speed"].tolist(),
            **state_info(states, st)}

    def unguided(m: EvalModel, metrics: dict, rows: list) -> None:
        if not settings.unguided_reference:
            return
        ref = generate_batched(m, states, np.arange(n), betas, t, settings, noise_generator(settings))
        rv = score_realism(ref.joints, ref.poses, cfg, pose_distance)
        ce = control_errors(ref.joints[torch.as_tensor(st)], goals, cfg)
        summ = finite_means_by_group(ce, groups)
        summ.update({k: finite_mean(v) for k, v in rv.items()})
        metrics["unguided"][m.name] = {**summ, **model_info(m, ref, n, t)}
        rows += result_rows(m.name, info, {**{k: v[st] for k, v in rv.items()}, **ce}, "unguided")

    spec = ProtocolRun(
        conditions=[Condition(st, guidance=guidance)], info=info, groups=groups,
        gt_info={"direction_deg": [None] * n, "speed": [None] * n, **state_info(states)},
        gt_summary=lambda vals, frames: {**finite_means_by_group(vals), **{k: None for k in CONTROL_METRICS},
                                         "num_frames": frames,
                                         "note": "real motion has no goal: control errors are not defined"},
        header={"conditions": {"directions_deg": list(settings.directions_deg), "speeds": list(settings.speeds),
                               "start_frame": cfg.control_start_frame, "relative_to": "initial facing"},
                "unguided": {}, "unsupported": {}, "diverged": {}},
        variant="guided", gt_variant="real", scores=lambda j: control_errors(j, goals, cfg),
        curves=lambda j: speed_by_goal(j, goals["speed"], cfg), tolerant=True, reference=unguided)
    return run(spec, models, states, settings, cfg, betas, pose_distance, skipped)


def run_protocol(models: Sequence[EvalModel], states: InitialStates, settings: ProtocolSettings,
                 cfg: MetricConfig, pose_distance=None, impulses: Mapping[str, Any] | None = None,
                 skipped: Mapping[str, str] | None = None, scores: Scores = no_scores) -> ProtocolResult:
    """Dispatch on ``settings.protocol`` (``scores``: realism and impulses, :func:`run_realism`)."""
    if settings.protocol == "realism":
        return run_realism(models, states, settings, cfg, pose_distance, skipped, scores)
    if settings.protocol == "impulses":
        if impulses is None:
            raise ValueError("the impulses protocol needs the impulse definitions (load_impulses)")
        return run_impulses(models, states, settings, cfg, impulses, pose_distance, skipped, scores)
    return run_cbg(models, states, settings, cfg, pose_distance, skipped)
