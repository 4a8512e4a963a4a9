"""Motion metrics (docs/evaluation.md) on world-frame joint sequences, Y-up, metres, 30 fps.

Every threshold and joint index lives in :class:`MetricConfig`; every metric returns a
:class:`MetricResult` (one value per sequence plus their mean), so numbers can always be reported
together with the settings that produced them (see :func:`realism_report`).

Inputs
------
- Joint sequences: ``(B, T, 22, 3)`` or ``(T, 22, 3)`` (torch or numpy), or a list/tuple of
  ``(T_i, 22, 3)`` sequences of different lengths (each is scored on its own; the mean is the
  unweighted mean over sequences). Unbatched input gives ``values`` of shape ``(1,)``.
- Body poses (ARD): the 21 body-joint rotations (SMPL-X joints 1..21, no root) per frame, as
  quaternions ``(..., 21, 4)`` (XYZW order by default), rotation matrices ``(..., 21, 3, 3)``,
  6D ``(..., 21, 6)`` (the project's first-two-rows convention) or axis-angle ``(..., 21, 3)``.
  Leading dims ``(B, T)``, ``(T,)`` or none.
- Planar (ground) vectors are given as ``(x, z)`` pairs in world metres (or m/s).

Definitions (h = height above ``floor_height`` along the up axis, "horizontal" = the two other axes)
------------------------------------------------------------------------------------------------
- ASR (PRIMAL, default): for t in 1..T-1 and each foot f in ``foot_joints``,
  ``v_f(t) = fps * || p_f(t) - p_f(t-1) ||_horizontal`` (m/s). Frame t skates iff BOTH feet satisfy
  ``|h_f(t)| < contact_height`` AND BOTH feet satisfy ``v_f(t) > skate_speed`` (strict).
  ASR = #skating frames / (T - 1).
- ASR, GMD/OmniControl variant (:func:`asr_gmd`): ``v_f`` as above, then smoothed by a centred
  moving average over ``gmd_window`` samples of the series v_f(1..T-1) (window t-(w-1)//2 .. t+w//2,
  i.e. t-2..t+2 for w = 5, truncated at the ends, averaging only the samples inside). Frame t skates
  iff EITHER foot has ``h_f(t) < gmd_contact_height`` (signed height: a foot under the floor is in
  contact) AND its own smoothed speed ``> gmd_skate_speed``. ASR_gmd = #skating frames / (T - 1).
- ANCR: frame t in 0..T-1 collides iff ``min_j h_j(t) < penetration_height`` over all 22 joints.
  ANCR = 1 - #colliding frames / T.
- ARD: see :class:`PoseManifold` (default, licence-free) and :class:`NrdfAdapter`; per-frame
  distances averaged over frames, then over sequences.
- Velocity error: pelvis horizontal position p(t) (or the mean over all joints with
  ``joint=None``); mean velocity from frame s = ``start_frame`` is the mean of the backward
  differences ``fps * (p(t) - p(t-1))`` for t = s+1..T-1, i.e. ``fps * (p(T-1) - p(s)) / (T-1-s)``;
  error = || mean velocity - goal || in m/s.
- Facing error: facing direction z(t) from the hips: x = J_lhip - J_rhip with its vertical part
  removed, normalised; z = x cross up (forward; for Y-up and x = +X this is +Z), as a unit ground
  vector. With the goal direction r normalised on the ground, ``mode="angle"`` (default) gives the
  mean over t = s..T-1 of the unsigned angle between z(t) and r in radians (in [0, pi]);
  ``mode="l2"`` gives the mean of || z(t) - r || (unitless, in [0, 2]).
- Target error: min over t = 0..T-1 of || p(t) - p(0) - offset || in metres (pelvis, ground plane).

Modules
-------
``config`` (:class:`MetricConfig`, :class:`MetricResult`, shared input handling), ``contact`` (ASR,
ASR GMD variant, ANCR), ``control`` (velocity, facing and target errors), ``pose_distance`` (ARD,
:class:`PoseManifold`, :class:`NrdfAdapter`) and ``report`` (:func:`realism_report`). This
package's public names are exported here.
"""
from __future__ import annotations

from primal.eval.metrics.config import MetricConfig, MetricResult
from primal.eval.metrics.contact import ancr, asr, asr_gmd
from primal.eval.metrics.control import facing_directions, facing_error, target_error, velocity_error
from primal.eval.metrics.pose_distance import (NrdfAdapter, PoseDistance, PoseManifold, ard, pose_geodesic,
                                               poses_to_matrices)
from primal.eval.metrics.report import realism_report

__all__ = [
    "MetricConfig", "MetricResult", "PoseDistance", "PoseManifold", "NrdfAdapter",
    "asr", "asr_gmd", "ancr", "ard", "velocity_error", "facing_error", "facing_directions",
    "target_error",
    "realism_report", "poses_to_matrices", "pose_geodesic",
]
