"""OmniControlNet-style baseline adaptor (docs/adaptation.md).

The control enters once, at the input of a copied stack: c_0 = h_0 + w e_y (h_0 the embedded
tokens); copied layer i: c_{i+1} = Ctrl_i(c_i); base layer i: h_{i+1} = Base_i(h_i) + w Zero_i(c_{i+1}).
Ctrl_i start as copies of the base blocks, Zero_i as zero Linears: the output equals the base
model's at initialisation. Only the copied stack, the zero Linears and the embedding train.
"""
from __future__ import annotations

import torch

from primal.models.adapt.base import CopiedStackAdaptor


class OmniControlNetAdaptor(CopiedStackAdaptor):
    method = "omnicontrolnet"

    def controlled(self, x_t, t, seed, e: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        we = (w[:, None] * e)[:, None]  # (B, 1, d)
        wz = w[:, None, None]

        def hook_factory(ctrl_call):
            stream = {}  # the copied stack's tokens; restarted at block 0 (the fast path runs chunks)

            def hook(i, h_in, h_out, rows):
                c = h_in + we[rows] if i == 0 else stream["c"]
                stream["c"] = c = ctrl_call(self.ctrl[i], c, rows)
                return h_out + wz[rows] * self.zero[i](c)
            return hook

        return self.run_stack(x_t, t, seed, hook_factory)
