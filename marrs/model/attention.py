"""Multi-head attention (paper Eq. 2) with a learned relative-position bias and a banded,
optionally causal mask.

Positions enter only as the distance i - j between query and key tokens (a bias per head
and distance), so a sliding window over a stream of any length computes exactly what the
whole clip computes: nothing depends on absolute time. Keys and values can be projected
once and cached (streaming), see `project_kv` / `attend`.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def allowed(q_pos: torch.Tensor, k_pos: torch.Tensor, window: int, causal: bool) -> torch.Tensor:
    """(Lq, Lk) bool: key j is visible to query i. Window = |i - j| < window [tokens]."""
    d = q_pos[:, None] - k_pos[None, :]
    ok = d.abs() < window
    return ok & (d >= 0) if causal else ok


class Attention(nn.Module):
    def __init__(self, width: int, heads: int, max_distance: int):
        super().__init__()
        self.heads = heads
        self.max_distance = max_distance
        self.q = nn.Linear(width, width)
        self.kv = nn.Linear(width, 2 * width)
        self.proj = nn.Linear(width, width)
        # Bias per head and clipped distance -max..max; zero = plain attention at init.
        self.rel_bias = nn.Parameter(torch.zeros(heads, 2 * max_distance + 1))

    def project_kv(self, context: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, S, w) -> k, v each (B, H, S, w/H)."""
        b, s, w = context.shape
        k, v = self.kv(context).view(b, s, 2, self.heads, w // self.heads).permute(2, 0, 3, 1, 4)
        return k, v

    def attend(self, x: torch.Tensor, k: torch.Tensor, v: torch.Tensor, q_pos: torch.Tensor,
               k_pos: torch.Tensor, visible: torch.Tensor) -> torch.Tensor:
        """x (B, Lq, w) attends keys k, v (B, H, Lk, dh); visible (Lq, Lk) bool."""
        b, lq, w = x.shape
        q = self.q(x).view(b, lq, self.heads, w // self.heads).transpose(1, 2)
        dist = (q_pos[:, None] - k_pos[None, :]).clamp(-self.max_distance, self.max_distance)
        bias = self.rel_bias[:, dist + self.max_distance]  # (H, Lq, Lk)
        bias = bias.masked_fill(~visible, float("-inf"))
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=bias.to(q.dtype))
        return self.proj(out.transpose(1, 2).reshape(b, lq, w))

    def forward(self, x: torch.Tensor, context: torch.Tensor, q_pos: torch.Tensor,
                k_pos: torch.Tensor, visible: torch.Tensor) -> torch.Tensor:
        k, v = self.project_kv(context)
        return self.attend(x, k, v, q_pos, k_pos, visible)
