"""Exponential moving average of a module's floating parameters and buffers.

The decay warms up as min(decay, (1 + n) / (10 + n)) after n updates, so short runs are
not dominated by the initial weights."""

from __future__ import annotations

from contextlib import contextmanager

import torch
from torch import nn


class EMA:
    def __init__(self, module: nn.Module, decay: float):
        self.decay = decay
        self.updates = 0
        self.shadow = {k: v.detach().clone() for k, v in module.state_dict().items()}

    @torch.no_grad()
    def update(self, module: nn.Module) -> None:
        self.updates += 1
        decay = min(self.decay, (1 + self.updates) / (10 + self.updates))
        for k, v in module.state_dict().items():
            s = self.shadow[k]
            if v.is_floating_point():
                s.lerp_(v, 1.0 - decay)
            else:
                s.copy_(v)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return self.shadow

    def load_state_dict(self, sd: dict[str, torch.Tensor], updates: int) -> None:
        for k, v in sd.items():
            self.shadow[k].copy_(v)
        self.updates = updates

    @contextmanager
    def applied(self, module: nn.Module):
        """The module carries the EMA weights inside the block, its own after."""
        saved = {k: v.detach().clone() for k, v in module.state_dict().items()}
        module.load_state_dict(self.shadow)
        try:
            yield module
        finally:
            module.load_state_dict(saved)
