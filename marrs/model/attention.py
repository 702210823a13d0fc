"""Multi-head attention (paper Eq. 2) with a learned relative-position bias and a banded,
optionally causal mask.

Positions enter only as the distance i - j between query and key tokens (a bias per head
and distance), so a sliding window over a stream of any length computes exactly what the
whole clip computes: nothing depends on absolute time. Keys and values can be projected
once and cached (streaming), see `project_kv` / `attend`.

Which keys a query sees and at which distance depends on the positions alone, and every
attention of a stack shares them: `Layout` computes them once per forward (or streaming
step) for all layers. At streaming sizes (a few queries of width 128) the model is bound
by per-op overhead, so this and the explicit softmax below are what keep a token cheap.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn


def allowed(q_pos: torch.Tensor, k_pos: torch.Tensor, window: int, causal: bool) -> torch.Tensor:
    """(Lq, Lk) bool: key j is visible to query i. Window = |i - j| < window [tokens]."""
    d = q_pos[:, None] - k_pos[None, :]
    ok = d.abs() < window
    return ok & (d >= 0) if causal else ok


class Layout(NamedTuple):
    """Query/key geometry shared by every attention over the same positions."""

    index: torch.Tensor  # (Lq, Lk) long: column of the relative-position bias table
    hidden: torch.Tensor  # (Lq, Lk) float: 0 where visible, -inf where not

    @staticmethod
    def of(q_pos: torch.Tensor, k_pos: torch.Tensor, window: int, causal: bool,
           dtype: torch.dtype = torch.float32) -> Layout:
        """`window` is also the bias table's clipping distance (`Attention.max_distance`)."""
        d = q_pos[:, None] - k_pos[None, :]
        vis = allowed(q_pos, k_pos, window, causal)
        hidden = torch.zeros(vis.shape, dtype=dtype, device=vis.device).masked_fill_(~vis, float("-inf"))
        return Layout(d.clamp(-window, window) + window, hidden)


class Attention(nn.Module):
    def __init__(self, width: int, heads: int, max_distance: int):
        super().__init__()
        self.heads = heads
        self.max_distance = max_distance
        self.scale = (width // heads) ** -0.5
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

    def attend(self, x: torch.Tensor, k: torch.Tensor, v: torch.Tensor, layout: Layout) -> torch.Tensor:
        """x (B, Lq, w) attends keys k, v (B, H, Lk, dh) as `layout` (Lq, Lk) allows."""
        b, lq, w = x.shape
        q = self.q(x).view(b, lq, self.heads, w // self.heads).transpose(1, 2)
        bias = self.rel_bias[:, layout.index] + layout.hidden.to(q.dtype)  # (H, Lq, Lk)
        att = torch.baddbmm(bias.expand(b, -1, -1, -1).reshape(-1, lq, k.shape[2]),
                            q.reshape(-1, lq, q.shape[-1]), k.reshape(-1, k.shape[2], k.shape[3]).mT,
                            alpha=self.scale)
        out = torch.bmm(att.softmax(-1), v.reshape(-1, v.shape[2], v.shape[3]))
        return self.proj(out.view(b, self.heads, lq, -1).transpose(1, 2).reshape(b, lq, w))

    def forward(self, x: torch.Tensor, context: torch.Tensor, layout: Layout) -> torch.Tensor:
        k, v = self.project_kv(context)
        return self.attend(x, k, v, layout)
