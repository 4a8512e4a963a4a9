"""The 267-d motion state: the one object that owns its slices (docs/state.md).

Order: transl (3) | root orientation 6D (6) | 21 body rotations 6D (126) |
22 joint positions (66, joint-major) | 22 joint velocities (66, same layout).
Velocities are forward differences J[i+1] - J[i] in metres per frame unless stated (m/s = x 30).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from primal.body.skeleton import NUM_JOINTS

FPS = 30.0  # the one frame rate of every state, window and rollout (files are resampled to it)


@dataclass(frozen=True)
class StateLayout:
    """Named slices of the state vector; ``dim`` is 267 for the 22-joint body."""

    num_joints: int = NUM_JOINTS

    @property
    def transl(self) -> slice:
        return slice(0, 3)

    @property
    def root6d(self) -> slice:
        return slice(3, 9)

    @property
    def pose6d(self) -> slice:
        return slice(9, 9 + 6 * (self.num_joints - 1))

    @property
    def rot6d(self) -> slice:
        """Root and body rotations together: (..., 6 * 22)."""
        return slice(3, 9 + 6 * (self.num_joints - 1))

    @property
    def params(self) -> slice:
        """Translation and all rotations (the body-model parameters)."""
        return slice(0, self.pose6d.stop)

    @property
    def joints(self) -> slice:
        start = self.pose6d.stop
        return slice(start, start + 3 * self.num_joints)

    @property
    def vels(self) -> slice:
        start = self.joints.stop
        return slice(start, start + 3 * self.num_joints)

    @property
    def dim(self) -> int:
        return self.vels.stop

    # --- views -----------------------------------------------------------------------------------
    def get_transl(self, x: torch.Tensor) -> torch.Tensor:
        return x[..., self.transl]

    def get_rot6d(self, x: torch.Tensor) -> torch.Tensor:
        """(..., 22, 6) root + body rotations."""
        return x[..., self.rot6d].reshape(*x.shape[:-1], self.num_joints, 6)

    def get_joints(self, x: torch.Tensor) -> torch.Tensor:
        """(..., 22, 3) joint positions."""
        return x[..., self.joints].reshape(*x.shape[:-1], self.num_joints, 3)

    def get_vels(self, x: torch.Tensor) -> torch.Tensor:
        """(..., 22, 3) joint velocities."""
        return x[..., self.vels].reshape(*x.shape[:-1], self.num_joints, 3)

    def pack(self, transl: torch.Tensor, rot6d: torch.Tensor, joints: torch.Tensor, vels: torch.Tensor) -> torch.Tensor:
        """Assemble (..., dim) from transl (..., 3), rot6d (..., 22, 6), joints and vels (..., 22, 3)."""
        lead = transl.shape[:-1]
        return torch.cat([transl, rot6d.reshape(*lead, -1), joints.reshape(*lead, -1), vels.reshape(*lead, -1)], -1)

    def replace(self, x: torch.Tensor, name: str, value: torch.Tensor) -> torch.Tensor:
        """Copy of ``x`` with slice ``name`` set to ``value`` (flattened to the slice's width)."""
        out = x.clone()
        sl = getattr(self, name)
        out[..., sl] = value.reshape(*x.shape[:-1], sl.stop - sl.start)
        return out


LAYOUT = StateLayout()
