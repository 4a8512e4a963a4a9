"""Classifier-based guidance (CBG, SPEC §6, paper Eq. 7-8) with analytic gradients.

Both losses read only the joint and velocity channels of the current clean estimate x0_hat
(B, N, D), in the canonical frame of the current segment and in the state's velocity units
(m/frame for the released models):

- Movement, Eq. 7:  L_move = || m * (mean_{i<N, j<22} V[i, j] - v_goal) ||^2, where V is the
  velocity channel and m a per-axis mask: all three axes by default (the paper's v_goal in R^3),
  or only x and z when ``horizontal=True`` or when v_goal is given as its xz part (2 numbers).
  The evaluation's velocity error is horizontal (SPEC §8); a 3-D goal with y = 0 additionally
  asks for no mean vertical drift.
  Exact gradient: dL/dV[i, j] = 2 m * (u - v_goal) / (22 N). The release drops the 1 / (22 N)
  factor and absorbs it into w_move; that is the default here (``exact_mean_gradient=False``),
  so the gradient on every velocity entry is 2 m * (u - v_goal). With ``exact_mean_gradient=True``
  the true gradient is used (scale w_move up by 22 N = 330 to get the same strength).
- Facing, Eq. 8:  L_facing = || z - r_goal ||^2 with z from the LAST state's hips:
  h = (J1 - J2) with its y part removed, n = h / |h|, z = n x up = (-n_z, 0, n_x);
  r_goal is a unit vector in the canonical xz plane (normalised here). Gradient flows into the
  last state's joints 1 and 2 (x and z coordinates only).

The guidance returned to the sampler is g = -(w_facing dL_facing + w_move dL_move), which the
sampler adds to the posterior mean as sigma_t * g for t > 0. Targets are canonical; use
:func:`goal_to_canonical` (or :class:`GuidanceTarget`) to re-express world targets in m/s in each
segment's frame.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from primal.body.skeleton import LEFT_HIP, RIGHT_HIP
from primal.motion.canonical import Frame, vectors_to_canonical
from primal.motion.layout import FPS, LAYOUT, StateLayout

W_MOVE = 50.0
W_FACING = 25.0


def _as_batch(v: torch.Tensor, dim: int) -> torch.Tensor:
    v = torch.as_tensor(v)
    if not v.is_floating_point():
        v = v.float()
    if v.shape[-1] != dim:
        raise ValueError(f"expected a goal with last dimension {dim}, got shape {tuple(v.shape)}")
    return v.reshape(-1, dim)


def _weight(w, like: torch.Tensor) -> torch.Tensor:
    """Scalar or per-sequence (B,) weight -> broadcastable (B or 1, 1, 1)."""
    return torch.as_tensor(w, dtype=like.dtype, device=like.device).reshape(-1, 1, 1)


class Guidance:
    """CBG on x0_hat (B, N, D) in the segment's canonical frame; ``guidance(x0_hat, t) -> g``.

    move_goal: (3,) or (B, 3) canonical mean velocity in state units, or (2,)/(B, 2) its xz part
      (then only x and z count). facing_goal: (3,)/(B, 3) or (2,)/(B, 2) xz direction; its
      vertical part is dropped and it is normalised. Either may be None. Weights are floats or
      per-sequence (B,) tensors (0 switches a sequence off).
    """

    def __init__(self, move_goal: torch.Tensor | None = None, facing_goal: torch.Tensor | None = None,
                 w_move=W_MOVE, w_facing=W_FACING, exact_mean_gradient: bool = False,
                 horizontal: bool = False, layout: StateLayout = LAYOUT, eps: float = 1e-8) -> None:
        self.layout = layout
        self.w_move, self.w_facing = w_move, w_facing
        self.exact_mean_gradient = exact_mean_gradient
        self.eps = eps
        self.move_goal = self.move_mask = None
        if move_goal is not None:
            move_goal = torch.as_tensor(move_goal)
            mask = torch.ones(3, dtype=move_goal.dtype, device=move_goal.device)
            if move_goal.shape[-1] == 2:
                move_goal = _as_batch(move_goal, 2)
                move_goal = torch.stack([move_goal[:, 0], torch.zeros_like(move_goal[:, 0]), move_goal[:, 1]], -1)
                horizontal = True
            else:
                move_goal = _as_batch(move_goal, 3)
            if horizontal:
                mask[1] = 0.0
            self.move_goal, self.move_mask = move_goal, mask
        self.facing_goal = None
        if facing_goal is not None:
            fg = torch.as_tensor(facing_goal)
            if fg.shape[-1] == 2:
                fg = _as_batch(fg, 2)
                fg = torch.stack([fg[:, 0], torch.zeros_like(fg[:, 0]), fg[:, 1]], -1)
            else:
                fg = _as_batch(fg, 3) * torch.tensor([1.0, 0.0, 1.0], dtype=fg.dtype, device=fg.device)
            norm = fg.norm(dim=-1, keepdim=True)
            if (norm < 1e-8).any():
                raise ValueError("facing goal has no horizontal component (it must point along the floor)")
            self.facing_goal = fg / norm

    @property
    def active(self) -> bool:
        return self.move_goal is not None or self.facing_goal is not None

    # --- losses (differentiable torch ops; for logging and for checking the gradients) --------
    def move_loss(self, x0: torch.Tensor) -> torch.Tensor:
        """L_move (B,)."""
        u = self.layout.get_vels(x0).mean(dim=(1, 2))  # (B, 3)
        r = (u - self.move_goal.to(x0)) * self.move_mask.to(x0)
        return (r * r).sum(-1)

    def _facing(self, x0: torch.Tensor):
        j = self.layout.get_joints(x0[:, -1])  # (B, 22, 3) last state
        d = j[:, LEFT_HIP] - j[:, RIGHT_HIP]
        h = torch.stack([d[:, 0], d[:, 2]], -1)  # (B, 2) horizontal part (x, z)
        hn = h.norm(dim=-1, keepdim=True).clamp_min(self.eps)
        n = h / hn
        z = torch.stack([-n[:, 1], torch.zeros_like(n[:, 0]), n[:, 0]], -1)  # n x up
        return z, n, hn

    def facing_loss(self, x0: torch.Tensor) -> torch.Tensor:
        """L_facing (B,)."""
        z, _, _ = self._facing(x0)
        r = z - self.facing_goal.to(x0)
        return (r * r).sum(-1)

    def losses(self, x0: torch.Tensor) -> dict[str, torch.Tensor]:
        out = {}
        if self.move_goal is not None:
            out["move"] = self.move_loss(x0)
        if self.facing_goal is not None:
            out["facing"] = self.facing_loss(x0)
        return out

    # --- analytic gradients ----------------------------------------------------------------------
    def move_grad(self, x0: torch.Tensor) -> torch.Tensor:
        """dL_move / dx0 (B, N, D); without the 1/(22N) factor unless ``exact_mean_gradient``."""
        lay = self.layout
        b, n = x0.shape[:2]
        u = lay.get_vels(x0).mean(dim=(1, 2))  # (B, 3)
        gu = 2.0 * (u - self.move_goal.to(x0)) * self.move_mask.to(x0)  # dL/du (B, 3)
        if self.exact_mean_gradient:
            gu = gu / (lay.num_joints * n)
        grad = torch.zeros_like(x0)
        grad[..., lay.vels] = gu[:, None, None, :].expand(b, n, lay.num_joints, 3).reshape(b, n, -1)
        return grad

    def facing_grad(self, x0: torch.Tensor) -> torch.Tensor:
        """dL_facing / dx0 (B, N, D): non-zero on the last state's hip joints (x, z) only."""
        lay = self.layout
        z, n, hn = self._facing(x0)
        gz = 2.0 * (z - self.facing_goal.to(x0))  # dL/dz (B, 3)
        gn = torch.stack([gz[:, 2], -gz[:, 0]], -1)  # dL/dn, since z = (-n_z, 0, n_x)
        gh = (gn - n * (n * gn).sum(-1, keepdim=True)) / hn  # through n = h / |h|
        g3 = torch.stack([gh[:, 0], torch.zeros_like(gh[:, 0]), gh[:, 1]], -1)  # (B, 3)
        grad = torch.zeros_like(x0)
        base = lay.joints.start
        grad[:, -1, base + 3 * LEFT_HIP: base + 3 * LEFT_HIP + 3] = g3
        grad[:, -1, base + 3 * RIGHT_HIP: base + 3 * RIGHT_HIP + 3] = -g3
        return grad

    def __call__(self, x0_hat: torch.Tensor, t: torch.Tensor | None = None) -> torch.Tensor | None:
        """g = -(w_f dL_f + w_m dL_m), the same shape as x0_hat; None when there is no goal."""
        if not self.active:
            return None
        g = torch.zeros_like(x0_hat)
        if self.move_goal is not None:
            g = g - _weight(self.w_move, x0_hat) * self.move_grad(x0_hat)
        if self.facing_goal is not None:
            g = g - _weight(self.w_facing, x0_hat) * self.facing_grad(x0_hat)
        return g


def goal_to_canonical(goal: torch.Tensor, frame: Frame, vel_scale: float = 1.0, kind: str = "velocity",
                      fps: float = FPS) -> torch.Tensor:
    """World target (B, 3) or (3,) -> the segment's canonical frame (B, 3).

    kind="velocity": a world velocity in m/s -> canonical state units (m/frame x ``vel_scale``):
      R_c^T v / fps * vel_scale. kind="direction": a world facing direction -> canonical unit
      vector in the xz plane (vertical part dropped, normalised).
    """
    goal = torch.as_tensor(goal, dtype=frame.rot.dtype, device=frame.rot.device)
    b = frame.rot.shape[0] if frame.rot.dim() > 2 else 1
    goal = goal.reshape(-1, 3).expand(b, 3)
    c = vectors_to_canonical(goal, frame)
    if kind == "velocity":
        return c * (vel_scale / fps)
    if kind == "direction":
        c = c * torch.tensor([1.0, 0.0, 1.0], dtype=c.dtype, device=c.device)
        norm = c.norm(dim=-1, keepdim=True)
        if (norm < 1e-8).any():
            raise ValueError("facing direction has no horizontal component")
        return c / norm
    raise ValueError(f"unknown goal kind {kind!r}; use 'velocity' or 'direction'")


@dataclass
class GuidanceTarget:
    """World-frame CBG targets in user units: velocity in m/s (B, 3)/(3,), facing direction.

    :meth:`for_frame` re-expresses them in a segment's canonical frame and builds the
    :class:`Guidance`. A guidance schedule in the rollout returns one of these per segment.
    """

    velocity: torch.Tensor | None = None
    facing: torch.Tensor | None = None
    w_move: float | torch.Tensor = W_MOVE
    w_facing: float | torch.Tensor = W_FACING
    exact_mean_gradient: bool = False
    horizontal: bool = False

    def for_frame(self, frame: Frame, vel_scale: float = 1.0, fps: float = FPS,
                  layout: StateLayout = LAYOUT) -> Guidance:
        move = None if self.velocity is None else goal_to_canonical(self.velocity, frame, vel_scale, "velocity", fps)
        face = None if self.facing is None else goal_to_canonical(self.facing, frame, kind="direction")
        return Guidance(move, face, w_move=self.w_move, w_facing=self.w_facing,
                        exact_mean_gradient=self.exact_mean_gradient, horizontal=self.horizontal, layout=layout)
