"""Rolling out a model from initial states in batches, and the real motion they continue."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from primal.data.initial_states import InitialStates
from primal.eval.protocols.settings import EvalModel, ProtocolSettings
from primal.rollout.postprocess import FLOOR_CLEARANCE


@dataclass
class Generated:
    """Generated motions, CPU float32, world frame."""

    joints: torch.Tensor        # (B, T, 22, 3)
    rotations: torch.Tensor     # (B, T, 22, 3, 3) or (B, T, 22, 3): root in the world, body local
    transl: torch.Tensor        # (B, T, 3)
    seconds: float

    @property
    def poses(self) -> torch.Tensor:
        """The 21 body joints' rotations (B, T, 21, ...)."""
        return self.rotations[:, :, 1:]


def generate_batched(model: EvalModel, states: InitialStates, index: np.ndarray, betas: torch.Tensor,
                     num_frames: int, settings: ProtocolSettings, generator: torch.Generator,
                     impulse=None, guidance=None, control=None) -> Generated:
    """Roll out ``model`` from the initial states ``index`` (with ``betas[index]``) in batches.

    ``guidance``: None or a callable ``(positions) -> GuidanceTarget`` given the positions in
    ``index`` of the rows of a batch (e.g. CBG condition numbers). ``control``: likewise
    ``(positions) -> controls`` for an adapted model (:attr:`EvalModel.control`; ignored by a model
    without one, e.g. the unadapted base)."""
    dev = torch.device(settings.device)
    h = model.required_frames
    transl_all, rot_all = states.init_frames(h)
    joints, rotations, transl = [], [], []
    t0 = time.perf_counter()
    for s in range(0, len(index), settings.batch_size):
        rows = index[s:s + settings.batch_size]
        rid = torch.as_tensor(rows, dtype=torch.long)
        kwargs = {}
        if impulse is not None:
            kwargs["impulse"] = impulse
        if guidance is not None:
            kwargs["guidance_schedule"] = guidance(np.arange(s, s + len(rows)))
        if control is not None and model.control is not None:
            kwargs["conditioner"] = model.control(control(np.arange(s, s + len(rows))))
        res = model.generator.generate(transl_all[rid].to(dev), rot_all[rid].to(dev), betas[rid].to(dev),
                                       num_frames, generator, **kwargs)
        joints.append(res.joints.detach().float().cpu())
        rotations.append(res.rotations.detach().float().cpu())
        transl.append(res.transl.detach().float().cpu())
    if dev.type == "cuda":
        torch.cuda.synchronize(dev)
    return Generated(torch.cat(joints), torch.cat(rotations), torch.cat(transl), time.perf_counter() - t0)


def noise_generator(settings: ProtocolSettings) -> torch.Generator:
    return torch.Generator(device=settings.device).manual_seed(int(settings.seed))


def ground_truth(states: InitialStates, num_frames: int, floor: str) -> tuple[torch.Tensor, torch.Tensor]:
    """Real joints (N, T, 22, 3) and body poses (N, T, 21, 3) of the first ``num_frames`` frames
    (the whole chunk when chunks are shorter than the generated motions)."""
    j = states.joints[:, :num_frames].astype(np.float64).copy()
    if floor == "initial":
        j[..., 1] += (FLOOR_CLEARANCE - j[:, :2, :, 1].reshape(len(j), -1).min(1))[:, None, None]
    elif floor == "min":
        j[..., 1] -= j[..., 1].reshape(len(j), -1).min(1)[:, None, None]
    return torch.from_numpy(j), torch.from_numpy(states.pose[:, :num_frames, 1:].astype(np.float64))
