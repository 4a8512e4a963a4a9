"""Evaluation protocols (docs/evaluation.md): realism (Tab. 1), responsiveness to impulses (Tab. 2), CBG control,
and for adapted models actions (Tab. 3) and target reaching (docs/adaptation.md#evaluation).

Modules: ``settings`` (what a run is given: one settings dataclass per protocol, shared fields in
:class:`ProtocolSettings`, :func:`protocol_settings` picks it), ``generation`` (batched rollouts, the real chunks),
``scoring`` (metrics, summaries, curves), ``runs`` (the one run loop and the three protocols as its
conditions), ``adaptation`` (the action and target protocols on the same loop), ``results`` (rows,
metrics JSON, merging per-model parts).

Every protocol follows the same steps, batched (a protocol is a few ``generate`` calls of up to
``batch_size`` sequences per model):

1. Initial states (:func:`primal.data.initial_states.select_initial_states`): each sequence of a test subset is cut into
   non-overlapping chunks of ``chunk_frames`` frames (starts 0, L, 2L, ...; a partial tail is
   dropped). When a subset holds more chunks than asked, ``count`` of them are chosen (seeded
   random, or the first ones); when it holds fewer, all of them are used and the shortfall is
   recorded (``requested`` / ``available`` / ``selected`` per subset): the embedded synthetic data
   are small.
2. Betas ~ N(0, betas_std^2 I), one draw per initial state (seeded), shared by all models and by
   every condition (impulse, direction, speed) of that state.
3. Per model: its first ``generator.required_frames`` frames of each chunk (2 for PRIMAL, history
   + 1 for the DiP/DART-style baselines) -> ``generator.generate(..., num_frames)``. Impulses go
   through ``impulse=`` (the baselines apply them to all their history frames themselves); CBG
   targets through ``guidance_schedule=GuidanceTarget(velocity, facing)`` in world m/s. The noise
   generator is re-seeded with ``seed`` for every model, so a model's numbers do not depend on
   which other models were evaluated.
4. Metrics of :mod:`primal.eval.metrics` per sequence (ASR, ASR GMD variant, ANCR, ARD; CBG adds
   velocity and facing errors from ``MetricConfig.control_start_frame``), their means overall and
   per group (subset / impulse / speed / direction).
5. Ground truth: the same metrics on the same real chunks (their first ``num_frames`` frames, or the
   whole chunk when ``chunk_frames < num_frames``; the sequences' own betas), so every table shows
   what real data score. For CBG the real motion has
   no goal, so its control errors are not defined (None).

ARD defaults to :class:`~primal.eval.metrics.PoseManifold` over training poses (the licence-free
nearest-pose geodesic distance, rad/joint): NOT the paper's NRDF unit (see :func:`ard_unit`).

CBG directions are relative to each initial state's facing (from its hips, frame 0), rotated
about +Y: 0 = forward, 90 = the body's left, 180 = backwards, 270 = its right. The goal velocity is
``speed * direction`` (y = 0) and, with ``facing``, the facing goal is that direction.
"""
from primal.data.initial_states import InitialStates, select_initial_states
from primal.eval.protocols.adaptation import adaptor_path, load_adapted_models, run_action, run_target, target_goals
from primal.eval.protocols.generation import Generated, generate_batched
from primal.eval.protocols.results import (ProtocolResult, finite_or_none, merge_metrics, traces_from_table,
                                           traces_table)
from primal.eval.protocols.runs import (CONTROL_METRICS, GROUND_TRUTH, cbg_goals, initial_facing, run_cbg,
                                        run_impulses, run_protocol, run_realism)
from primal.eval.protocols.scoring import (ard_unit, build_pose_distance, describe_pose_distance, finite_means_by_group,
                                           score_realism, traces)
from primal.eval.protocols.settings import (ADAPT_PROTOCOLS, PROTOCOLS, SETTINGS, ActionSettings, CbgSettings,
                                            EvalModel, ImpulsesSettings, ProtocolSettings, RealismSettings,
                                            TargetSettings, checkpoint_path, load_models, protocol_settings,
                                            random_betas)

__all__ = [
    "ADAPT_PROTOCOLS", "CONTROL_METRICS", "GROUND_TRUTH", "PROTOCOLS", "SETTINGS", "ActionSettings", "CbgSettings",
    "ImpulsesSettings", "RealismSettings", "TargetSettings", "protocol_settings", "adaptor_path", "load_adapted_models",
    "run_action", "run_target", "target_goals", "EvalModel", "Generated", "InitialStates", "ProtocolResult",
    "ProtocolSettings", "ard_unit", "build_pose_distance", "cbg_goals", "checkpoint_path", "describe_pose_distance",
    "finite_means_by_group", "finite_or_none", "generate_batched", "initial_facing", "load_models", "merge_metrics",
    "random_betas", "run_cbg", "run_impulses", "run_protocol", "run_realism", "score_realism", "select_initial_states",
    "traces", "traces_from_table", "traces_table",
]
