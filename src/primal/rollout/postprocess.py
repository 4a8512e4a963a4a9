"""Test-time post-processing of generated segments (docs/rollout.md), all batched and canonical-frame.

Three independent steps, each switchable from :class:`primal.rollout.generator.RolloutConfig`:

- :func:`reproject_seed`: the seed's joint channel becomes FK of its own parameters
  ("joint re-projection"), so errors of the predicted joint channel do not feed back.
- :func:`snap_to_ground`: one vertical shift per segment so that the lowest of all N x 22 FK
  joints sits at ``height`` (1 cm above the WORLD floor in the rollout, which accounts for the
  canonical origin's height); the joint channel is shifted by the same amount (the release forgot).
- :func:`inertialize`: the offset between the first generated state and the seed decays over the
  segment, ``x_i -= d0 (1 + w t_i) exp(-w t_i)``, t_i = i / fps, so the first state equals the seed.
  All 267 dims are blended linearly, 6D rotations included (as the paper does; the rotations are
  re-orthonormalised by Gram-Schmidt when decoded).

Shapes: states (B, N, D), seed (B, D), betas (B, K); D = ``layout.dim``.
"""
from __future__ import annotations

import math

import torch

from primal.body.models import BodyModel
from primal.motion.layout import FPS, LAYOUT, StateLayout
from primal.motion.states import joints_of_states


def reproject_seed(state: torch.Tensor, body: BodyModel, betas: torch.Tensor,
                   layout: StateLayout = LAYOUT) -> torch.Tensor:
    """Seed (B, D) whose joint channel is replaced by FK of its (canonical) parameters.

    Only the joint channel changes; translation, rotations and velocities are kept.
    """
    return layout.replace(state, "joints", joints_of_states(state, body, betas, layout))


FLOOR_CLEARANCE = 0.01  # m: a snapped (or initial) pose's lowest joint stands this far above the floor y = 0


def snap_to_ground(states: torch.Tensor, body: BodyModel, betas: torch.Tensor, height=FLOOR_CLEARANCE,
                   layout: StateLayout = LAYOUT, return_shift: bool = False):
    """Shift each segment (B, N, D) vertically so its lowest FK joint (over N x 22) is at ``height``.

    Changes exactly translation-y and the y coordinate of every joint in the joint channel, by
    the same per-sequence amount; rotations and velocities are untouched. ``height`` is a float
    or a per-sequence (B,) tensor, in the coordinates of ``states``: the canonical frame's origin
    is the seed's pelvis, height included, so the rollout passes ``0.01 - origin_y`` to snap to
    1 cm above the world floor. With ``return_shift`` also returns the shift (B,) in metres.
    """
    joints = joints_of_states(states, body, betas, layout)  # (B, N, 22, 3)
    lowest = joints[..., 1].flatten(1).amin(dim=1)  # (B,)
    shift = torch.as_tensor(height, dtype=states.dtype, device=states.device) - lowest  # (B,)
    out = states.clone()
    ty = layout.transl.start + 1
    out[..., ty] += shift[:, None]
    jy = torch.arange(layout.joints.start + 1, layout.joints.stop, 3, device=states.device)
    out[..., jy] += shift[:, None, None]
    return (out, shift) if return_shift else out


def inertialization_weights(num_states: int, w: float = 10.0, fps: float = FPS,
                            device=None, dtype=torch.float32) -> torch.Tensor:
    """(N,) decay profile (1 + w t_i) exp(-w t_i) with t_i = i / fps; equals 1 at i = 0."""
    t = torch.arange(num_states, dtype=torch.float64) / fps  # on the CPU in double, then moved
    return ((1.0 + w * t) * torch.exp(-w * t)).to(device=device, dtype=dtype)


def inertialize(x_hat: torch.Tensor, seed: torch.Tensor, w: float = 10.0, fps: float = FPS,
                seed_rate: torch.Tensor | None = None) -> torch.Tensor:
    """Blend a segment (B, N, D) into its seed (B, D): x_i -= d0 (1 + w t_i) exp(-w t_i).

    d0 = x_hat[:, 0] - seed over all dims, so the first state becomes exactly the seed and the
    correction fades out (about 5 % left after half a second with w = 10). With ``seed_rate``
    (B, D), the timeline's change per frame at the seed (seed minus the state before it), the
    velocity offset v0 = (x_hat[1] - x_hat[0]) - seed_rate is blended out too (inertialization with
    a velocity term): x_i -= (d0 + (v0 + w d0) t_i) exp(-w t_i), t_i = i / fps, v0 per second, so
    the segment leaves the seed at the rate the timeline arrived with.
    """
    if not math.isfinite(w) or w < 0:
        raise ValueError(f"inertialization rate w must be a finite non-negative number, got {w}")
    d0 = x_hat[:, 0] - seed  # (B, D)
    if seed_rate is None or x_hat.shape[1] < 2:
        f = inertialization_weights(x_hat.shape[1], w, fps, x_hat.device, x_hat.dtype)  # (N,)
        out = x_hat - d0[:, None, :] * f[None, :, None]
    else:
        t = (torch.arange(x_hat.shape[1], dtype=torch.float64) / fps).to(x_hat.device, x_hat.dtype)  # (N,)
        v0 = ((x_hat[:, 1] - x_hat[:, 0]) - seed_rate) * fps  # (B, D) per second
        decay = torch.exp(-w * t)[None, :, None]
        out = x_hat - (d0[:, None] + (v0 + w * d0)[:, None] * t[None, :, None]) * decay
    out[:, 0] = seed  # exact (the formula gives it up to rounding)
    return out
