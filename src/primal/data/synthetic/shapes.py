"""Body shapes: the subjects' betas and the rest joints they give."""
from __future__ import annotations

import numpy as np
import torch

from primal.body.models import BodyModel
from primal.body.skeleton import NUM_BETAS

SHAPE_BETAS = 10        # betas that carry shape here (the rest are zero)
BETA_STD = 0.7


def _rest(body: BodyModel, betas: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return body.rest_joints(torch.as_tensor(betas[:SHAPE_BETAS], dtype=torch.float32)).double().numpy()


def sample_betas(rng: np.random.Generator) -> np.ndarray:
    """(16,) subject shape: the first 10 ~ N(0, 0.7^2) clipped to +-2, the remaining 6 zero."""
    b = np.zeros(NUM_BETAS)
    b[:SHAPE_BETAS] = np.clip(rng.normal(0.0, BETA_STD, SHAPE_BETAS), -2.0, 2.0)
    return b
