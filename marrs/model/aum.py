"""Adaptive Unit Modulation (paper Eq. 6-9): each unit's fusion embedding modulates the
other's, token by token (so causality is kept).

    scale_b, shift_b = Linear(X_b);   X_h' = (1 + scale_b) * LN(X_h) + shift_b
and the same from hands to body. The paper writes scale * LN(x) + shift; "1 +" with the
Linear zero-initialised starts the model at plain LN (an unmodulated unit) and lets
training learn the modulation. Modes for the ablations: both, none, body_to_hands,
hands_to_body; a unit that receives no modulation gets LN alone.
"""

from __future__ import annotations

import torch
from torch import nn

from marrs.model.config import AUM_MODES
from marrs.model.errors import ConfigError


class Modulation(nn.Module):
    def __init__(self, width: int):
        super().__init__()
        self.to_scale_shift = nn.Linear(width, 2 * width)
        nn.init.zeros_(self.to_scale_shift.weight)
        nn.init.zeros_(self.to_scale_shift.bias)

    def forward(self, x_normed: torch.Tensor, source: torch.Tensor) -> torch.Tensor:
        scale, shift = self.to_scale_shift(source).chunk(2, -1)
        return (1 + scale) * x_normed + shift


class AUM(nn.Module):
    def __init__(self, width: int, mode: str = "both"):
        super().__init__()
        if mode not in AUM_MODES:
            raise ConfigError(f"AUM mode {mode!r} is not one of: {', '.join(AUM_MODES)}")
        self.mode = mode
        self.norm_body = nn.LayerNorm(width, elementwise_affine=False)
        self.norm_hands = nn.LayerNorm(width, elementwise_affine=False)
        self.body_to_hands = Modulation(width) if mode in ("both", "body_to_hands") else None
        self.hands_to_body = Modulation(width) if mode in ("both", "hands_to_body") else None

    def forward(self, body: torch.Tensor, hands: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Fusion embeddings (B, L, w) of both units -> final embeddings (Eq. 7, 9)."""
        nb, nh = self.norm_body(body), self.norm_hands(hands)
        out_h = self.body_to_hands(nh, body) if self.body_to_hands is not None else nh
        out_b = self.hands_to_body(nb, hands) if self.hands_to_body is not None else nb
        return out_b, out_h
