"""Classifier-based guidance (CBG, docs/control.md, paper Eq. 7-8) with analytic gradients.

Both losses read only the joint and velocity channels of the current clean estimate x0_hat
(B, N, D), in the canonical frame of the current segment and in the state's velocity units
(m/frame for the released models):

- Movement, Eq. 7:  L_move = || m * (mean_{i<N, j<22} V[i, j] - v_goal) ||^2, where V is the
  velocity channel and m a per-axis mask: all three axes by default (the paper's v_goal in R^3),
  or only x and z when ``horizontal=True`` or when v_goal is given as its xz part (2 numbers).
  The evaluation's velocity error is horizontal (docs/evaluation.md); a 3-D goal with y = 0 additionally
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

A second, well-scaled formulation, :class:`ProjectionGuidance` (``GuidanceTarget(mode="projection")``),
corrects x0_hat itself, in its own units, before each reverse step (and after the last one):
the segment is turned about its first state's pelvis by a yaw that grows linearly along the
segment, towards the facing goal (at most ``max_turn_deg`` per segment), and its pelvis track is
sheared towards the goal velocity (at most ``max_dv`` m/s per segment). Both act on the
parameters the next segment is built from (translation, root orientation) and move the joint and
velocity channels with them, so reprojection keeps the push.

Every default (mode, weights, caps): :class:`primal.rollout.settings.GuidanceSettings`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from primal.body.rotations import mat_to_6d, sixd_to_mat
from primal.body.skeleton import LEFT_HIP, PELVIS, RIGHT_HIP
from primal.motion.canonical import Frame, vectors_to_canonical
from primal.motion.layout import FPS, LAYOUT, StateLayout
from primal.rollout.settings import GUIDANCE, MODES, W_FACING, W_MOVE, GuidanceSettings

__all__ = ["GUIDANCE", "MODES", "W_FACING", "W_MOVE", "Guidance", "GuidanceSettings", "GuidanceTarget",
           "ProjectionGuidance", "goal_to_canonical", "heading_angle", "hip_facing"]


def _as_batch(v: torch.Tensor, dim: int) -> torch.Tensor:
    v = torch.as_tensor(v)
    if not v.is_floating_point():
        v = v.float()
    if v.shape[-1] != dim:
        raise ValueError(f"expected a goal with last dimension {dim}, got shape {tuple(v.shape)}")
    return v.reshape(-1, dim)


def hip_facing(joints: torch.Tensor, eps: float = 1e-8):
    """Facing of bodies (B, 22, 3) from the hips: (z (B, 3), n (B, 2), |h| (B, 1)), where h is the
    horizontal (x, z) part of left hip - right hip, n = h / |h| and z = n x up = (-n_z, 0, n_x)."""
    d = joints[:, LEFT_HIP] - joints[:, RIGHT_HIP]
    h = torch.stack([d[:, 0], d[:, 2]], -1)
    hn = h.norm(dim=-1, keepdim=True).clamp_min(eps)
    n = h / hn
    return torch.stack([-n[:, 1], torch.zeros_like(n[:, 0]), n[:, 0]], -1), n, hn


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
                 w_move=GUIDANCE.w_move, w_facing=GUIDANCE.w_facing,
                 exact_mean_gradient: bool = GUIDANCE.exact_mean_gradient, horizontal: bool = GUIDANCE.horizontal,
                 layout: StateLayout = LAYOUT, eps: float = 1e-8) -> None:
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
        return hip_facing(self.layout.get_joints(x0[:, -1]), self.eps)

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


def _yaw(angle: torch.Tensor) -> torch.Tensor:
    """Rotations (..., 3, 3) about +Y by ``angle`` (...) radians (x towards -z for positive angles)."""
    c, s = torch.cos(angle), torch.sin(angle)
    o, z = torch.ones_like(c), torch.zeros_like(c)
    return torch.stack([torch.stack([c, z, s], -1), torch.stack([z, o, z], -1),
                        torch.stack([-s, z, c], -1)], -2)


def heading_angle(v: torch.Tensor) -> torch.Tensor:
    """Yaw (...) of a horizontal direction v (..., 3) about +Y, 0 along +z, +90 deg along +x."""
    return torch.atan2(v[..., 0], v[..., 2])


class ProjectionGuidance:
    """Well-scaled CBG: corrects x0_hat (B, N, D) towards the goals in x0's own units (module docstring).

    move_goal: (B, 3) canonical mean velocity in state units (only x and z are used); facing_goal:
    (B, 3) canonical direction. ``rate`` is the fraction of the remaining error corrected per call
    (scaled by the weights' ratio to the defaults, so 0 switches a goal off), within the caps.
    """

    def __init__(self, move_goal: torch.Tensor | None = None, facing_goal: torch.Tensor | None = None,
                 w_move=GUIDANCE.w_move, w_facing=GUIDANCE.w_facing, vel_scale: float = 1.0, fps: float = FPS,
                 max_dv: float = GUIDANCE.max_dv, max_turn_deg: float = GUIDANCE.max_turn_deg, rate: float = 1.0,
                 final: bool = GUIDANCE.final, layout: StateLayout = LAYOUT) -> None:
        self.layout, self.vel_scale, self.fps = layout, float(vel_scale), float(fps)
        self.final = final  # also correct the sampler's last estimate (the segment that is returned)
        self.move_goal = None if move_goal is None else _as_batch(move_goal, 3) / self.vel_scale  # m/frame
        self.facing_goal = None if facing_goal is None else _as_batch(facing_goal, 3)
        self.move_rate = rate * torch.as_tensor(w_move, dtype=torch.float32).reshape(-1, 1) / W_MOVE
        self.face_rate = rate * torch.as_tensor(w_facing, dtype=torch.float32).reshape(-1) / W_FACING
        self.max_step = max_dv / self.fps       # m/frame per segment
        self.max_turn = math.radians(max_turn_deg)

    @property
    def active(self) -> bool:
        return self.move_goal is not None or self.facing_goal is not None

    def _turn(self, x: torch.Tensor) -> torch.Tensor:
        lay = self.layout
        b, n = x.shape[:2]
        j = lay.get_joints(x)  # (B, N, 22, 3)
        facing = hip_facing(j[:, -1])[0]
        err = heading_angle(self.facing_goal.to(x)) - heading_angle(facing)
        err = torch.remainder(err + math.pi, 2 * math.pi) - math.pi  # (-pi, pi]
        phi = (self.face_rate.to(x) * err).clamp(-self.max_turn, self.max_turn)  # (B,)
        u = (torch.arange(n + 1, device=x.device, dtype=x.dtype) / max(n - 1, 1)).clamp(max=1.0)
        ease = u * u * (3 - 2 * u)  # smoothstep: the turn adds no angular velocity at the seed or the end
        rot = _yaw(phi[:, None] * ease)  # (B, N + 1, 3, 3): state i turned by phi s(i / (N - 1))
        pivot = (j[:, :1, PELVIS] * torch.tensor([1.0, 0.0, 1.0], dtype=x.dtype, device=x.device))[:, :, None]
        v = lay.get_vels(x)  # (B, N, 22, 3): v_i = (J_{i+1} - J_i) x vel_scale
        ext = torch.cat([j, (j[:, -1] + v[:, -1] / self.vel_scale)[:, None]], 1)  # J_0 .. J_N
        new_ext = torch.einsum("bnij,bnkj->bnki", rot, ext - pivot) + pivot
        new_j = new_ext[:, :n]
        out = x.clone()
        out[..., lay.transl] = lay.get_transl(x) + (new_j[:, :, PELVIS] - j[:, :, PELVIS])
        root = sixd_to_mat(x[..., lay.root6d])  # (B, N, 3, 3)
        out[..., lay.root6d] = mat_to_6d(rot[:, :n] @ root)
        out[..., lay.joints] = new_j.reshape(b, n, -1)
        out[..., lay.vels] = ((new_ext[:, 1:] - new_ext[:, :-1]) * self.vel_scale).reshape(b, n, -1)
        return out

    def _move(self, x: torch.Tensor) -> torch.Tensor:
        lay = self.layout
        b, n = x.shape[:2]
        tr = lay.get_transl(x)
        u = (tr[:, -1] - tr[:, 0]) / max(n - 1, 1)  # (B, 3) mean pelvis displacement per frame
        mask = torch.tensor([1.0, 0.0, 1.0], dtype=x.dtype, device=x.device)
        d = self.move_rate.to(x) * (self.move_goal.to(x) - u) * mask
        norm = d.norm(dim=-1, keepdim=True)
        d = d * (self.max_step / norm.clamp_min(1e-12)).clamp(max=1.0)  # (B, 3) at most max_dv
        ramp = torch.arange(n, device=x.device, dtype=x.dtype)[None, :, None] * d[:, None]  # (B, N, 3)
        out = x.clone()
        out[..., lay.transl] = tr + ramp
        out[..., lay.joints] = (lay.get_joints(x) + ramp[:, :, None]).reshape(b, n, -1)
        out[..., lay.vels] = (lay.get_vels(x) + d[:, None, None] * self.vel_scale).reshape(b, n, -1)
        return out

    def correct(self, x0_hat: torch.Tensor, t: int | None = None) -> torch.Tensor:
        """x0_hat (B, N, D) turned towards the facing goal, then sheared towards the velocity goal."""
        x = x0_hat
        if self.facing_goal is not None:
            x = self._turn(x)
        if self.move_goal is not None:
            x = self._move(x)
        return x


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
    :class:`Guidance` (mode "gradient") or :class:`ProjectionGuidance` (mode "projection"). A guidance
    schedule in the rollout returns one of these per segment. The fields after ``facing`` are those
    of :class:`GuidanceSettings` (its defaults; :meth:`of` takes a whole one).
    """

    velocity: torch.Tensor | None = None
    facing: torch.Tensor | None = None
    w_move: float | torch.Tensor = GUIDANCE.w_move
    w_facing: float | torch.Tensor = GUIDANCE.w_facing
    exact_mean_gradient: bool = GUIDANCE.exact_mean_gradient
    horizontal: bool = GUIDANCE.horizontal
    mode: str = GUIDANCE.mode
    max_dv: float = GUIDANCE.max_dv
    max_turn_deg: float = GUIDANCE.max_turn_deg
    final: bool = GUIDANCE.final

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"unknown guidance mode {self.mode!r}; expected one of {MODES}")

    @classmethod
    def of(cls, settings: GuidanceSettings, velocity: torch.Tensor | None = None,
           facing: torch.Tensor | None = None) -> GuidanceTarget:
        """The targets ``velocity`` / ``facing`` guided as ``settings`` say."""
        return cls(velocity=velocity, facing=facing, **settings.as_dict())

    def for_frame(self, frame: Frame, vel_scale: float = 1.0, fps: float = FPS,
                  layout: StateLayout = LAYOUT):
        move = None if self.velocity is None else goal_to_canonical(self.velocity, frame, vel_scale, "velocity", fps)
        face = None if self.facing is None else goal_to_canonical(self.facing, frame, kind="direction")
        if self.mode == "projection":
            return ProjectionGuidance(move, face, self.w_move, self.w_facing, vel_scale, fps, self.max_dv,
                                      self.max_turn_deg, final=self.final, layout=layout)
        return Guidance(move, face, w_move=self.w_move, w_facing=self.w_facing,
                        exact_mean_gradient=self.exact_mean_gradient, horizontal=self.horizontal, layout=layout)
