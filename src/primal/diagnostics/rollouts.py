"""The rollouts of one fidelity row: free-running from the initial states, teacher-forced (every
segment seeded from the real frames), and the spread of one segment over noise draws.

Inputs go to the rollout's ``device``; the joints come back on the CPU, where the measures are
taken. The noise generators stay on the CPU (the sampler moves their draws), so a row draws the
same noise on every device.
"""
from __future__ import annotations

import numpy as np
import torch

from primal.body.rotations import aa_to_mat

SPREAD_DRAWS = 8  # noise draws of :func:`spread`


def teacher_forced(gen, states, betas: torch.Tensor, num_frames: int, generator, device: str = "cpu") -> torch.Tensor:
    """Joints (B, T, 22, 3): segment s starts from the real frames at s x 14 (no self-feeding);
    the seams between segments are breaks (:func:`~primal.diagnostics.measures.fidelity_stats`)."""
    per = gen.frames_per_segment
    h = gen.required_frames
    out = []
    for start in range(0, num_frames, per):
        n = min(per, num_frames - start)
        if start + h > states.chunk_frames:
            break
        tr = torch.from_numpy(np.ascontiguousarray(states.transl[:, start:start + h])).float().to(device)
        rot = aa_to_mat(torch.from_numpy(np.ascontiguousarray(states.pose[:, start:start + h])).float()).to(device)
        out.append(gen.generate(tr, rot, betas, n, generator).joints.cpu())
    return torch.cat(out, 1)


def rollout(gen, spec: dict, states, betas: torch.Tensor, num_frames: int, seed: int, batch: int,
            device: str = "cpu") -> tuple[torch.Tensor, range | tuple, float, int]:
    """World joints (B, T, 22, 3) of one row (``betas`` on ``device``), the frames where the motion
    restarts, the spread of one segment over noise draws (:func:`spread`) and the frames per segment."""
    sp = spread(gen, states, betas, seed, device=device)
    g = torch.Generator().manual_seed(seed)
    per = gen.frames_per_segment
    if spec["teacher"]:
        return teacher_forced(gen, states, betas, num_frames, g, device), range(0, num_frames, per), sp, per
    tr, rot = states.init_frames(gen.required_frames, device)
    parts = [gen.generate(tr[i:i + batch], rot[i:i + batch], betas[i:i + batch], num_frames, g).joints.cpu()
             for i in range(0, len(tr), batch)]
    return torch.cat(parts), (), sp, per


def spread(gen, states, betas: torch.Tensor, seed: int, draws: int = SPREAD_DRAWS, device: str = "cpu") -> float:
    """Mean spread (m, std over ``draws`` noise draws) of the pelvis at the end of the first segment
    from the same real seed: 0 means the model ignores its noise and returns one (mean) future."""
    tr, rot = states.init_frames(gen.required_frames, device)
    ends = torch.stack([gen.generate(tr, rot, betas, gen.frames_per_segment,
                                     torch.Generator().manual_seed(seed + d)).joints.cpu()[:, -1, 0][:, [0, 2]]
                        for d in range(draws)])  # (draws, B, 2)
    return float(ends.std(0).norm(dim=-1).mean())
