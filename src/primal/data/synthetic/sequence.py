"""One synthetic clip: plan, controls, pose, translation and the trailing-leg IK, in that order."""
from __future__ import annotations

import numpy as np
import torch

from primal.body.models import BodyModel, MannequinBody
from primal.body.rotations import mat_to_aa
from primal.body.skeleton import NUM_BETAS
from primal.data.synthetic.common import KINDS, MIN_SECONDS, SyntheticSequence
from primal.data.synthetic.contacts import _hold_trailing, _translation
from primal.data.synthetic.controls import _calibrate, _controls
from primal.data.synthetic.plans import _plan
from primal.data.synthetic.pose import _pose, _Style
from primal.data.synthetic.shapes import _rest


def generate_sequence(kind: str, seconds: float, fps: float, betas: np.ndarray, rng: np.random.Generator,
                      body: BodyModel | None = None, style_rng: np.random.Generator | None = None,
                      _cache: dict | None = None) -> SyntheticSequence:
    """One synthetic clip of ``kind`` (see ``KINDS``), ``seconds`` long at ``fps``, Y-up.

    ``rng`` drives the plan and the motion; ``style_rng`` (default: ``rng``) the subject's manner.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown synthetic sequence kind {kind!r}; known: {', '.join(KINDS)}")
    if not seconds >= MIN_SECONDS or not fps > 0:
        raise ValueError(f"a synthetic clip needs seconds >= {MIN_SECONDS:g} and fps > 0 (got {seconds}, {fps})")
    body = body if body is not None else MannequinBody()
    betas = np.asarray(betas, dtype=np.float64).reshape(-1)
    if betas.shape[0] < NUM_BETAS:
        betas = np.pad(betas, (0, NUM_BETAS - betas.shape[0]))
    style = _Style.sample(style_rng if style_rng is not None else rng)
    rest = _rest(body, betas)
    key = (betas.tobytes(), style)
    if _cache is not None and key in _cache:
        table = _cache[key]
    else:
        table = _calibrate(rest, style)
        if _cache is not None:
            _cache[key] = table
    n = max(2, int(round(seconds * fps)))
    segs = _plan(kind, n / fps, rng)
    ctrl = _controls(segs, fps, n, rng, rest, style, table)
    posed = _pose(ctrl, style, rest)
    start = rng.uniform(-0.5, 0.5, 2)
    transl = _translation(posed, fps, ctrl.v_air, start)
    posed = _hold_trailing(posed, transl, rest)
    # the re-posed trailing/swing leg must not dip below the floor: lift where needed (vertical only)
    transl[:, 1] += np.maximum(0.0, -(posed.soles[..., 1].min(axis=(1, 2)) + transl[:, 1]))
    aa = mat_to_aa(torch.from_numpy(posed.rotmats)).numpy()                # (T, 22, 3)
    return SyntheticSequence(kind=kind, fps=float(fps), betas=betas, transl=transl, root_orient=aa[:, 0],
                             body_pose=aa[:, 1:], segments=segs)
