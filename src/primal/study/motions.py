"""The study's motions: ours and each baseline from the evaluation protocols' initial states.

Realism pairs come from the Tab. 1 protocol's initial states, impulse pairs from Tab. 2's, each
with the protocol's random betas and seed (:mod:`primal.eval.protocols`): ``count`` states are
drawn (seeded) from the protocol's, and ours and every baseline roll out from each with the same
betas and the same noise seed (``generate_batched``, re-seeded per model as in the protocols).
"""
from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from primal.body.rotations import mat_to_aa
from primal.data.clip import Motion
from primal.eval.protocols import EvalModel, InitialStates, ProtocolSettings, generate_batched, random_betas
from primal.motion.layout import FPS
from primal.study.sets import StudyPair



def rollout_motions(model: EvalModel, states: InitialStates, index: np.ndarray, betas: torch.Tensor,
                    num_frames: int, settings: ProtocolSettings, impulse=None) -> list[Motion]:
    """``model`` from the states ``index`` (betas[index]), noise seeded with ``settings.seed`` -> Motions."""
    gen = generate_batched(model, states, index, betas, num_frames, settings,
                           torch.Generator(device=settings.device).manual_seed(int(settings.seed)), impulse=impulse)
    transl, rot = gen.transl.numpy(), gen.rotations
    aa = (mat_to_aa(rot) if rot.shape[-2:] == (3, 3) else rot).numpy().astype(np.float32)
    return [Motion(transl=transl[i].astype(np.float32), root_orient=aa[i, :, 0], body_pose=aa[i, :, 1:],
                   betas=betas[int(r)].numpy().astype(np.float32), fps=FPS,
                   source="study rollout")   # no model name: a renderer may write it into the video
            for i, r in enumerate(index)]


def choose_states(n_states: int, count: int, seed: int, stream: str = "") -> np.ndarray:
    """``count`` of ``n_states`` indices without replacement (all when fewer), sorted, seeded by (seed, stream)."""
    if count >= n_states:
        return np.arange(n_states)
    rng = np.random.default_rng([int(seed), zlib.crc32(f"study {stream}".encode())])
    return np.sort(rng.choice(n_states, size=int(count), replace=False))


def _state(states: InitialStates, i: int) -> dict[str, Any]:
    return {"subset": states.subsets[i], "sequence": states.names[i], "start": int(states.starts[i]),
            "index": int(i)}


def study_pairs(ours: EvalModel, baselines: Sequence[EvalModel], states: InitialStates, settings: ProtocolSettings,
                count: int, num_frames: int, impulses: Mapping[str, Any] | None = None) -> list[StudyPair]:
    """The pairs of one protocol: realism, ``count`` states per baseline; impulses, ``count`` per
    impulse (of ``settings.impulse_names``) per baseline. The same states for every baseline."""
    betas = random_betas(len(states), settings.num_betas, settings.betas_std, settings.seed)
    conditions: list[tuple[dict[str, Any], Any]] = [({}, None)]
    if settings.protocol == "impulses":
        if not impulses:
            raise ValueError("the impulses study needs the impulse definitions (load_impulses)")
        names = list(settings.impulse_names) or list(impulses)
        missing = [k for k in names if k not in impulses]
        if missing:
            raise ValueError(f"unknown impulses {missing}; defined: {sorted(impulses)}")
        conditions = [({"impulse": k}, impulses[k]) for k in names]
    elif settings.protocol != "realism":
        raise ValueError(f"a study compares realism or impulses, not {settings.protocol!r}")
    pairs = []
    for cond, impulse in conditions:
        index = choose_states(len(states), count, settings.seed, cond.get("impulse", "realism"))
        mine = rollout_motions(ours, states, index, betas, num_frames, settings, impulse)
        for base in baselines:
            theirs = rollout_motions(base, states, index, betas, num_frames, settings, impulse)
            pairs += [StudyPair(base.name, a, b, _state(states, int(i)), int(settings.seed), dict(cond))
                      for i, a, b in zip(index, mine, theirs)]
    return pairs
