"""Training losses (docs/diffusion.md): L = L_simple + s (w_fk L_FK + w_fkv L_FKV + w_c L_contact), s = 1
on raw states (the paper) and ``standardised_fk_scale`` when L_simple is taken on standardised states.
L_contact (w_c = 0 in the paper) is MDM's foot-contact term: the predicted feet stay put where the data's do."""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from primal.body.models import BodyModel
from primal.body.skeleton import FEET
from primal.motion.layout import LAYOUT, StateLayout
from primal.motion.states import joints_of_states


@dataclass
class LossWeights:
    fk: float = 1.0
    fkv: float = 1.0
    # On standardised states L_simple is ~30x larger than on raw ones while the FK terms stay in
    # metres: this factor on both FK terms restores the paper's balance (docs/diffusion.md#losses)
    standardised_fk_scale: float = 1.0
    # MDM's foot-contact term (not the paper's): the FK velocity of each foot joint where the data's foot
    # moves slower than ``contact_speed`` (m/frame); 0 leaves it out
    foot_contact: float = 0.0
    contact_speed: float = 0.005    # 0.15 m/s at 30 fps: ASR's skating speed


def diffusion_losses(x0_hat: torch.Tensor, x0: torch.Tensor, betas: torch.Tensor, body: BodyModel,
                     weights: LossWeights = LossWeights(), layout: StateLayout = LAYOUT,
                     vel_scale: float = 1.0, channel_std: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """Per-term losses and their weighted sum ``loss``.

    L_simple: MSE over all channels; L_FK: FK of the predicted params vs the GT joint channel
    (all N states); L_FKV: forward differences of those FK joints (N-1) vs the first N-1 GT
    velocities, in m/frame (the GT velocities are divided by ``vel_scale``). ``channel_std`` (D,):
    L_simple on standardised states (error / std), as a model that normalises sees them, and the FK
    terms scaled by ``weights.standardised_fk_scale``.
    """
    simple = F.mse_loss(x0_hat, x0) if channel_std is None else ((x0_hat - x0) / channel_std).square().mean()
    scale = 1.0 if channel_std is None else weights.standardised_fk_scale
    joints_hat = joints_of_states(x0_hat, body, betas, layout)
    fk = F.mse_loss(joints_hat, layout.get_joints(x0))
    # in m/frame whatever the state's unit, so that the unit changes the velocity channel's weight
    # in L_simple only (an m/s L_FKV is 900x larger and swamps L_FK: the root yaw then goes astray)
    vel_hat, vel = joints_hat[:, 1:] - joints_hat[:, :-1], layout.get_vels(x0)[:, :-1] / vel_scale
    fkv = F.mse_loss(vel_hat, vel)
    out = {"simple": simple, "fk": fk, "fkv": fkv}
    fk_terms = weights.fk * fk + weights.fkv * fkv
    if weights.foot_contact:
        feet = list(FEET)
        planted = (vel[:, :, feet].norm(dim=-1) < weights.contact_speed).unsqueeze(-1)
        out["contact"] = (vel_hat[:, :, feet] * planted).square().mean()
        fk_terms = fk_terms + weights.foot_contact * out["contact"]
    return {"loss": simple + scale * fk_terms, **out}
