"""PRIMAL's per-block ControlNet adaptor (the method, docs/adaptation.md).

For every block i of the frozen base:  h_o = Base_i(h);  h_c = Ctrl_i(h + w e_y);
h <- h_o + w Zero_i(h_c), with e_y broadcast to all tokens. Ctrl_i starts as a copy of Base_i,
Zero_i is a Linear(d, d) with zero weight and bias, so at initialisation h = h_o in every block
and the output is the base model's, exactly. Only Ctrl_i, Zero_i and the control embedding train.
"""
from __future__ import annotations

import torch

from primal.models.adapt.base import CopiedStackAdaptor


class ControlNetAdaptor(CopiedStackAdaptor):
    method = "controlnet"

    def controlled(self, x_t, t, seed, e: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        we = (w[:, None] * e)[:, None]  # (B, 1, d): broadcast to every token
        wz = w[:, None, None]  # (B, 1, 1)

        def hook_factory(ctrl_call):
            def hook(i, h_in, h_out, rows):
                h_c = ctrl_call(self.ctrl[i], h_in + we[rows], rows)
                return h_out + wz[rows] * self.zero[i](h_c)
            return hook

        return self.run_stack(x_t, t, seed, hook_factory)
