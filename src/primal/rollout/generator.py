"""The one batched autoregressive rollout (docs/rollout.md, §9): every use case (evaluation, impulses, CBG,
adaptors through ``conditioner``, the DiP- and DART-style baselines) goes through
:meth:`Rollout.segments`.

A model declares how it is conditioned and what it returns (the defaults are PRIMAL's):
  ``history`` H (default 1)    clean states it is conditioned on: the last H world frames, all in
                               the canonical frame of the LAST of them (the seed). H = 1: the
                               condition is the seed state (B, D); H > 1: the history (B, H, D).
  ``horizon`` N                states the sampler returns per segment.
  ``includes_seed`` (True)     whether the returned state 0 re-predicts the seed (PRIMAL: the 15
                               states start at the seed) or all N states are new frames that follow
                               the seed (the baselines: DiP's N future frames, DART's 8).
So ``required_frames`` = H + 1 initial world frames (H history frames, plus one for the last one's
velocity) and a segment covers the timeline from the seed: L = N states with the seed included,
L = N + 1 states (the seed prepended) otherwise; it adds L - 1 frames.

Procedure, per batch of B sequences:

0. Start from H + 1 world frames (transl, local rotations) and betas; shift the translation so the
   lowest FK joint of those frames is ``cfg.initial_height`` above the floor. The first history is
   frames 0..H-1 with joints J_i and velocities (J_{i+1} - J_i) (x ``vel_scale``); its last frame
   (frame H-1; frame 0 for PRIMAL) is the first seed.
1. Per segment: the canonical frame is set by the seed's world joints; the history states =
   (canonical params, joints, velocities); their joint channel is FK of their params when
   ``reproject``. The impulse is added on the first segment only (or, given as a callable, on every
   segment it returns one for), to every history state (for
   PRIMAL: the seed; for the baselines: all H frames, docs/evaluation.md); the guidance target of this
   segment (``guidance_schedule``) is re-expressed in this frame.
2. K denoising steps: ``sampler.sample(model, condition, K, generator=, guidance=)`` -> (B, N, D).
3. Post-process (each switchable): snap the N returned states to the ground (1 cm above the world
   floor, i.e. ``snap_height - origin_y`` in canonical coordinates), then, when the model
   re-predicts the seed, inertialize into it (a model whose states all follow the seed has no
   offset to blend: its history conditioning is what keeps the boundary continuous).
4. Map back to the world (frame rotation and origin; pelvis-aware translation); yield the
   segment's states 0..L-2 (14 new frames for PRIMAL's N = 15: the seed and 13 more; the seed and
   N - 1 more for the baselines); state L-1 becomes the next seed. The last H states of the
   timeline (params, joints: FK when ``reproject`` else the predicted channel, velocity: the
   predicted channel) are kept in world coordinates as the next history and re-canonicalized
   into the new seed's frame by step 1.

Memory is constant in the rollout length: only the history crosses segments; :meth:`generate` adds
the preallocated output buffer of exactly ``num_frames`` frames. Outputs start at the first seed
(input frame H-1): world translation (B, n, 3), local rotations with a world root
(B, n, 22, 3, 3) (or axis-angle (B, n, 22, 3)), and world joints (B, n, 22, 3) = FK of the output
params (or the mapped joint channel).
"""
from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import torch

from primal.body.models import BodyModel
from primal.body.rotations import mat_to_aa
from primal.body.skeleton import LEFT_HIP, PELVIS, RIGHT_HIP
from primal.motion import canonical as cn
from primal.motion.layout import FPS, LAYOUT, StateLayout
from primal.motion.states import joints_of_params, states_to_world, world_to_states
from primal.rollout.guidance import Guidance, GuidanceTarget, ProjectionGuidance
from primal.rollout.impulses import apply_impulse
from primal.rollout.postprocess import FLOOR_CLEARANCE, inertialize, reproject_seed, snap_to_ground


MIN_HIP_WIDTH = 1e-3   # m: a seed whose hips are closer horizontally defines no canonical frame
MAX_DISTANCE = 1e5     # m: a pelvis farther from the world origin means the rollout diverged


class RolloutError(RuntimeError):
    """Raised when a segment produces non-finite values (names the sequence and the segment)."""


@dataclass
class RolloutConfig:
    """Switches and numbers of the rollout (docs/rollout.md); defaults are the paper's."""

    num_steps: int = 50              # K denoising steps per segment
    reproject: bool = True           # next seed's joints = FK of its params (else predicted joints)
    snap: bool = True                # ground snapping of each segment
    inertialize: bool = True         # inertialization blending into the seed (models that re-predict it)
    snap_height: float = FLOOR_CLEARANCE         # lowest FK joint of a snapped segment (m)
    initial_height: float | None = FLOOR_CLEARANCE  # lowest joint of the input frames (None: no shift)
    inertial_w: float = 10.0         # decay rate w of the inertialization (1/s)
    inertial_velocity: bool = False  # also blend out the velocity offset at the seam (from the 2nd segment)
    vel_scale: float = 1.0           # state velocity unit: 1 = m/frame (released), 30 = m/s
    seed_velocity: str = "predicted"  # next seed's velocity: "predicted" channel, or "fk" (backward
                                      # difference of the FK joints of the last two states)
    fps: float = FPS
    rotations: str = "rotmat"        # output rotations: "rotmat" (22, 3, 3) or "aa" (22, 3)
    output_joints: str = "fk"        # "fk" (FK of the output params) or "predicted" (joint channel)
    output_device: str | None = None  # where generate() keeps its buffer (None: the inputs' device)

    def __post_init__(self) -> None:
        if self.num_steps < 1:
            raise ValueError(f"num_steps must be >= 1, got {self.num_steps}")
        if self.rotations not in ("rotmat", "aa"):
            raise ValueError(f"rotations must be 'rotmat' or 'aa', got {self.rotations!r}")
        if self.output_joints not in ("fk", "predicted"):
            raise ValueError(f"output_joints must be 'fk' or 'predicted', got {self.output_joints!r}")
        if self.seed_velocity not in ("predicted", "fk"):
            raise ValueError(f"seed_velocity must be 'predicted' or 'fk', got {self.seed_velocity!r}")
        if self.vel_scale <= 0:
            raise ValueError(f"vel_scale must be positive, got {self.vel_scale}")


@dataclass
class SegmentTiming:
    """Wall-clock seconds of one segment (CUDA is synchronised before each reading)."""

    canonicalize: float = 0.0
    denoise: float = 0.0
    postprocess: float = 0.0

    @property
    def total(self) -> float:
        return self.canonicalize + self.denoise + self.postprocess


@dataclass
class Segment:
    """World-frame output of one segment: frames ``start .. start + n - 1`` of the rollout.

    ``states`` is the segment from its seed on (L states; for a model that does not re-predict
    the seed, the seed followed by the N returned states); ``history`` the H canonical states the
    model was conditioned on (the seed is its last).
    """

    index: int
    start: int
    transl: torch.Tensor      # (B, n, 3)
    rotations: torch.Tensor   # (B, n, 22, 3, 3) or (B, n, 22, 3); root in world, body local
    joints: torch.Tensor      # (B, n, 22, 3)
    states: torch.Tensor      # (B, L, D) post-processed canonical states of the segment, seed first
    seed: torch.Tensor        # (B, D) canonical seed (the last history state; impulse included)
    frame: cn.Frame           # the segment's canonical frame (rot (B, 3, 3), origin (B, 3))
    timing: SegmentTiming
    history: torch.Tensor | None = None  # (B, H, D) canonical history given to the sampler
    next_history: tuple | None = None    # world (transl, rotations, joints, vels) (B, H, ...) of the next segment

    @property
    def num_frames(self) -> int:
        return self.transl.shape[1]


@dataclass
class RolloutResult:
    transl: torch.Tensor      # (B, F, 3)
    rotations: torch.Tensor   # (B, F, 22, 3, 3) or (B, F, 22, 3)
    joints: torch.Tensor      # (B, F, 22, 3)
    timing: dict = field(default_factory=dict)  # totals in seconds, segment count, per-frame mean


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


class Rollout:
    """Autoregressive generator: ``Rollout(model, sampler, body, cfg).generate(...)``.

    model: ``model(x_t (B, N, D), t (B,), condition) -> x0_hat`` with ``model.horizon`` = N and the
    optional ``history`` / ``includes_seed`` attributes of the module docstring; condition = the
    seed (B, D) when ``history`` is 1, else the history (B, H, D).
    sampler: ``sampler.sample(model, condition, num_steps, generator=None, guidance=None) -> (B, N, D)``.
    """

    runtime = "torch"  # what executes ``model`` (:func:`primal.rollout.factory.load_generator` sets it)

    def __init__(self, model, sampler, body: BodyModel, cfg: RolloutConfig | None = None,
                 layout: StateLayout = LAYOUT) -> None:
        self.model, self.sampler, self.body = model, sampler, body
        self.cfg = cfg or RolloutConfig()
        self.layout = layout
        self.horizon = int(getattr(model, "horizon", 15))
        self.history = int(getattr(model, "history", 1))
        self.includes_seed = bool(getattr(model, "includes_seed", True))
        if self.history < 1:
            raise ValueError(f"model.history must be >= 1, got {self.history}")
        if self.horizon < (2 if self.includes_seed else 1):
            raise ValueError(f"model.horizon must be >= {2 if self.includes_seed else 1} "
                             f"({'seed + new states' if self.includes_seed else 'new states'}), got {self.horizon}")

    @property
    def required_frames(self) -> int:
        """Initial world frames per sequence: the H history frames and one more for the last velocity."""
        return self.history + 1

    @property
    def frames_per_segment(self) -> int:
        return self.horizon - 1 if self.includes_seed else self.horizon

    def num_segments(self, num_frames: int) -> int:
        return -(-num_frames // self.frames_per_segment)

    # --- helpers ---------------------------------------------------------------------------------
    def _canonical_history(self, transl, rotmats, joints, vels, pelvis, betas, frame: cn.Frame | None = None):
        """World history (B, H, ...) -> (frame of its last state, or ``frame`` when given; canonical
        history states (B, H, D))."""
        frame = cn.canonical_frame(joints[:, -1]) if frame is None else frame
        hist = world_to_states(transl, rotmats, joints, vels, pelvis, frame, self.layout)
        if self.cfg.reproject:
            hist = reproject_seed(hist, self.body, betas, self.layout)
        return frame, hist

    def next_seed(self, segment: Segment, betas: torch.Tensor) -> torch.Tensor:
        """The canonical seed (B, D) that the segment after ``segment`` is conditioned on (no impulse)."""
        _, hist = self._canonical_history(*segment.next_history, self.body.pelvis_rest(betas), betas)
        return hist[:, -1]

    @staticmethod
    def _check_diverged(joints: torch.Tensor, segment: int, start: int, n: int) -> None:
        """Raise when the seed pose (B, 22, 3) cannot define a canonical frame: the hips (>= 5 cm
        apart on any body) closer than 1 mm horizontally, or the pelvis beyond 100 km (float32
        resolution there is 8 mm). Both mean the motion diverged (e.g. guidance weights too large)."""
        hips = joints[:, LEFT_HIP] - joints[:, RIGHT_HIP]
        width = hips[:, [0, 2]].norm(dim=-1)  # (B,)
        far = joints[:, PELVIS].norm(dim=-1)  # (B,)
        bad = (width < MIN_HIP_WIDTH) | (far > MAX_DISTANCE)
        if bool(bad.any()):
            seqs = bad.nonzero().flatten().tolist()
            i = seqs[0]
            raise RolloutError(
                f"motion diverged in sequence {i} at segment {segment} (frames {start}..{start + n - 1}): its seed has "
                f"the hips {float(width[i]):.2g} m apart horizontally and the pelvis {float(far[i]):.3g} m from the "
                f"origin, so no canonical frame exists; affected sequences: {seqs}. Lower the guidance weights "
                f"(see reports/diagnostics/cbg_weights) or check the checkpoint")

    @staticmethod
    def _check_finite(x: torch.Tensor, what: str, segment: int, start: int, n: int) -> None:
        bad = ~torch.isfinite(x.flatten(1)).all(dim=1)
        if bool(bad.any()):
            seqs = bad.nonzero().flatten().tolist()
            raise RolloutError(
                f"non-finite {what} in sequence {seqs[0]} at segment {segment} (frames {start}..{start + n - 1}); "
                f"affected sequences: {seqs}")

    def _guidance(self, schedule, index: int, start: int, frame: cn.Frame):
        if schedule is None:
            return None
        ready = (GuidanceTarget, Guidance, ProjectionGuidance)
        target = schedule(index, start) if callable(schedule) and not isinstance(schedule, ready) else schedule
        if target is None:
            return None
        if isinstance(target, (Guidance, ProjectionGuidance)):  # already canonical (e.g. a fixed canonical goal)
            return target
        if isinstance(target, GuidanceTarget):
            return target.for_frame(frame, self.cfg.vel_scale, self.cfg.fps, self.layout)
        raise TypeError(f"guidance schedule returned {type(target).__name__}; expected GuidanceTarget, Guidance or None")

    # --- the rollout -----------------------------------------------------------------------------
    def segments(self, init_transl: torch.Tensor, init_rotmats: torch.Tensor, betas: torch.Tensor,
                 num_frames: int, generator: torch.Generator | None = None, impulse=None,
                 guidance_schedule=None, conditioner: Callable | None = None) -> Iterator[Segment]:
        """Yield world-frame segments until ``num_frames`` frames were produced (last one truncated).

        init_transl (B, H+1, 3), init_rotmats (B, H+1, 22, 3, 3) world (root in world, body local),
        H + 1 = ``required_frames``; betas (B, K). ``impulse``: Impulse, per-sequence list, or None
        (first segment only, added to every history state), or a callable
        ``(segment_index) -> Impulse | list | None`` evaluated per segment (live control: the demo).
        ``guidance_schedule``: None, a GuidanceTarget / Guidance for every segment, or a callable
        ``(segment_index, start_frame) -> GuidanceTarget | Guidance | None``. ``conditioner``:
        optional ``(model, frame, segment_index) -> model`` for per-segment conditions (e.g. a
        world target re-expressed in the segment's frame).
        """
        cfg, lay = self.cfg, self.layout
        if num_frames < 1:
            raise ValueError(f"num_frames must be >= 1, got {num_frames}")
        b, h, f = init_transl.shape[0], self.history, self.required_frames
        if init_transl.shape != (b, f, 3) or init_rotmats.shape != (b, f, lay.num_joints, 3, 3):
            raise ValueError(f"expected init_transl (B, {f}, 3) and init_rotmats (B, {f}, {lay.num_joints}, 3, 3); "
                             f"got {tuple(init_transl.shape)} and {tuple(init_rotmats.shape)}")
        if betas.dim() != 2 or betas.shape[0] != b:
            raise ValueError(f"expected betas (B={b}, K), got {tuple(betas.shape)}")
        device = init_transl.device
        per_seg = self.frames_per_segment
        with torch.no_grad():
            pelvis = self.body.pelvis_rest(betas)  # (B, 3)
            transl = init_transl.clone()
            joints = joints_of_params(self.body, betas, transl, init_rotmats)  # (B, H+1, 22, 3)
            if cfg.initial_height is not None:
                shift = cfg.initial_height - joints[..., 1].flatten(1).amin(1)  # (B,)
                transl[..., 1] += shift[:, None]
                joints[..., 1] += shift[:, None, None]
            # the history (B, H, ...), kept in world coordinates between segments; its last frame is the seed
            h_transl, h_rot = transl[:, :h], init_rotmats[:, :h]
            h_joints, h_vels = joints[:, :h], (joints[:, 1:] - joints[:, :-1]) * cfg.vel_scale
            del transl, joints
            before_seed = None  # world (transl, rot, joints, vels) of the state before the seed

        # no_grad only around each segment's work, never across a yield: a generator suspended inside
        # `with torch.no_grad()` leaves gradients off in its caller's thread (and for good if dropped)
        for index in range(self.num_segments(num_frames)):
            with torch.no_grad():
                start = index * per_seg
                n = min(per_seg, num_frames - start)
                timing = SegmentTiming()
                _sync(device)
                t0 = time.perf_counter()
                self._check_diverged(h_joints[:, -1], index, start, n)
                frame, hist = self._canonical_history(h_transl, h_rot, h_joints, h_vels, pelvis, betas)
                kick = impulse(index) if callable(impulse) else (impulse if index == 0 else None)
                if kick is not None:
                    hist = torch.stack([apply_impulse(hist[:, k], kick, cfg.vel_scale, lay, cfg.fps)
                                        for k in range(h)], dim=1)
                seed = hist[:, -1]  # (B, D)
                guidance = self._guidance(guidance_schedule, index, start, frame)
                model = conditioner(self.model, frame, index) if conditioner is not None else self.model
                _sync(device)
                t1 = time.perf_counter()
                x = self.sampler.sample(model, seed if h == 1 else hist, cfg.num_steps, generator=generator,
                                        guidance=guidance)
                _sync(device)
                t2 = time.perf_counter()
                if x.shape != (b, self.horizon, lay.dim):
                    raise RolloutError(f"sampler returned shape {tuple(x.shape)} at segment {index}; "
                                       f"expected {(b, self.horizon, lay.dim)}")
                self._check_finite(x, "denoised states", index, start, n)
                if cfg.snap:
                    # the canonical origin sits at the seed's pelvis height: snap to the world floor
                    x = snap_to_ground(x, self.body, betas, cfg.snap_height - frame.origin[:, 1], lay)
                if cfg.inertialize and self.includes_seed:
                    rate = None
                    if before_seed is not None:  # the timeline's state velocity at the seed (per frame)
                        _, prev = self._canonical_history(*before_seed, pelvis, betas, frame=frame)
                        rate = hist[:, -1] - prev[:, -1]
                    x = inertialize(x, seed, cfg.inertial_w, cfg.fps, seed_rate=rate)
                self._check_finite(x, "post-processed states", index, start, n)
                x = x if self.includes_seed else torch.cat([seed[:, None], x], dim=1)  # (B, L, D), seed first

                # back to the world
                w_transl, w_rot, pred_joints = states_to_world(x, pelvis, frame, lay)  # (B, L, ...)
                need_fk = cfg.output_joints == "fk" or cfg.reproject or cfg.seed_velocity == "fk"
                fk_joints = joints_of_params(self.body, betas, w_transl, w_rot) if need_fk else None
                out_joints = fk_joints if cfg.output_joints == "fk" else pred_joints
                rot_out = w_rot[:, :n] if cfg.rotations == "rotmat" else mat_to_aa(w_rot[:, :n])
                self._check_finite(torch.cat([w_transl.flatten(1), w_rot.flatten(1), out_joints.flatten(1)], 1),
                                   "world outputs", index, start, n)
                # the next history: the last H frames of the timeline (state L-1 is the next seed)
                length = x.shape[1]
                k = min(h, length - 1)  # of them from this segment, the rest carried over
                tail = slice(length - k, length)
                n_joints = fk_joints[:, tail] if cfg.reproject else pred_joints[:, tail]
                if cfg.seed_velocity == "fk":  # J[i] - J[i-1]: the forward difference one frame earlier
                    n_vels = (fk_joints[:, tail] - fk_joints[:, length - k - 1: length - 1]) * cfg.vel_scale
                else:
                    n_vels = cn.vectors_to_world(lay.get_vels(x[:, tail]), frame)
                new = (w_transl[:, tail], w_rot[:, tail], n_joints, n_vels)
                if k < h:
                    new = tuple(torch.cat([old[:, k - h:], nw], dim=1) for old, nw in
                                zip((h_transl, h_rot, h_joints, h_vels), new))
                h_transl, h_rot, h_joints, h_vels = new
                if cfg.inertialize and cfg.inertial_velocity and self.includes_seed:
                    j_prev = fk_joints if cfg.reproject else pred_joints
                    before_seed = (w_transl[:, -2:-1], w_rot[:, -2:-1], j_prev[:, -2:-1],
                                   cn.vectors_to_world(lay.get_vels(x[:, -2:-1]), frame))
                _sync(device)
                t3 = time.perf_counter()
                timing.canonicalize, timing.denoise, timing.postprocess = t1 - t0, t2 - t1, t3 - t2
                segment = Segment(index=index, start=start, transl=w_transl[:, :n], rotations=rot_out,
                                  joints=out_joints[:, :n], states=x, seed=seed, frame=frame, timing=timing,
                                  history=hist, next_history=new)
            yield segment

    def generate(self, init_transl: torch.Tensor, init_rotmats: torch.Tensor, betas: torch.Tensor,
                 num_frames: int, generator: torch.Generator | None = None, impulse=None,
                 guidance_schedule=None, conditioner: Callable | None = None,
                 on_segment: Callable[[Segment], None] | None = None) -> RolloutResult:
        """Run :meth:`segments` into preallocated world-frame arrays of exactly ``num_frames`` frames.

        ``on_segment``: called with every segment as it is produced (progress, printing); the
        timing holds the totals and one entry per segment."""
        if num_frames < 1:
            raise ValueError(f"num_frames must be >= 1, got {num_frames}")
        b, nj = init_transl.shape[0], self.layout.num_joints
        dev = torch.device(self.cfg.output_device) if self.cfg.output_device else init_transl.device
        dt = init_transl.dtype
        rot_shape = (b, num_frames, nj, 3, 3) if self.cfg.rotations == "rotmat" else (b, num_frames, nj, 3)
        transl = torch.empty(b, num_frames, 3, device=dev, dtype=dt)
        rotations = torch.empty(rot_shape, device=dev, dtype=dt)
        joints = torch.empty(b, num_frames, nj, 3, device=dev, dtype=dt)
        tot = SegmentTiming()
        per_segment = []
        for seg in self.segments(init_transl, init_rotmats, betas, num_frames, generator, impulse,
                                 guidance_schedule, conditioner):
            sl = slice(seg.start, seg.start + seg.num_frames)
            transl[:, sl] = seg.transl.to(dev)
            rotations[:, sl] = seg.rotations.to(dev)
            joints[:, sl] = seg.joints.to(dev)
            tm = seg.timing
            tot.canonicalize += tm.canonicalize
            tot.denoise += tm.denoise
            tot.postprocess += tm.postprocess
            per_segment.append({"segment": seg.index, "start": seg.start, "frames": seg.num_frames,
                                "canonicalize_s": tm.canonicalize, "denoise_s": tm.denoise,
                                "postprocess_s": tm.postprocess, "total_s": tm.total})
            if on_segment is not None:
                on_segment(seg)
        timing = {"canonicalize_s": tot.canonicalize, "denoise_s": tot.denoise, "postprocess_s": tot.postprocess,
                  "total_s": tot.total, "segments": len(per_segment), "frames": num_frames,
                  "seconds_per_frame": tot.total / max(num_frames, 1), "per_segment": per_segment}
        return RolloutResult(transl=transl, rotations=rotations, joints=joints, timing=timing)
