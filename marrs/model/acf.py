"""Action-Conditioned Fusion (paper Eq. 3-5) for one unit, stacked into layers.

Per layer, pre-norm with residuals:
    actor:   Y' = Y + Attn(Y, Y, Y);            Y' += MLP(Y')             (Eq. 3)
    reactor: X' = X + Attn(X, X, X);            (Eq. 4, X has [MASK] tokens)
             X' += Attn(X', Y', Y');            X' += MLP(X')             (Eq. 5)
The actor branch never reads the reactor. Online (causal) masks: reactor token i sees
reactor tokens <= i and actor tokens <= i; every attention is limited to `window` tokens.

The streaming form (one new actor token and a few reactor tokens against cached
keys/values, both units at once) is `marrs.model.acf_stream`.
"""

from __future__ import annotations

import torch
from torch import nn

from marrs.model.attention import Attention, Layout
from marrs.model.config import GeneratorConfig


class MLP(nn.Sequential):
    def __init__(self, width: int, ratio: float):
        hidden = int(width * ratio)
        super().__init__(nn.Linear(width, hidden), nn.GELU(), nn.Linear(hidden, width))


class ACFLayer(nn.Module):
    def __init__(self, cfg: GeneratorConfig):
        super().__init__()
        w, h, m = cfg.width, cfg.heads, cfg.context_tokens
        self.a_norm1, self.a_norm2 = nn.LayerNorm(w), nn.LayerNorm(w)
        self.a_attn, self.a_mlp = Attention(w, h, m), MLP(w, cfg.mlp_ratio)
        self.r_norm1, self.r_norm2, self.r_norm3 = nn.LayerNorm(w), nn.LayerNorm(w), nn.LayerNorm(w)
        self.c_norm = nn.LayerNorm(w)  # on the actor's Y' before it becomes keys/values
        self.r_self, self.r_cross = Attention(w, h, m), Attention(w, h, m)
        self.r_mlp = MLP(w, cfg.mlp_ratio)
        self.window, self.causal = cfg.context_tokens, cfg.causal

    def actor(self, y: torch.Tensor, layout: Layout) -> torch.Tensor:
        """The actor branch (Eq. 3): y (B, L, w); `layout` over its positions."""
        h = self.a_norm1(y)
        y = y + self.a_attn(h, h, layout)
        return y + self.a_mlp(self.a_norm2(y))

    def reactor(self, x: torch.Tensor, y: torch.Tensor, layout: Layout) -> torch.Tensor:
        """The reactor branch (Eq. 4-5) given this layer's actor output y (same positions)."""
        h = self.r_norm1(x)
        x = x + self.r_self(h, h, layout)
        x = x + self.r_cross(self.r_norm2(x), self.c_norm(y), layout)
        return x + self.r_mlp(self.r_norm3(x))


class ACF(nn.Module):
    """The layer stack of one unit; returns the reactor's fusion embeddings (B, L, w)."""

    def __init__(self, cfg: GeneratorConfig):
        super().__init__()
        self.layers = nn.ModuleList(ACFLayer(cfg) for _ in range(cfg.layers))
        self.window, self.causal = cfg.context_tokens, cfg.causal

    def layout(self, pos: torch.Tensor) -> Layout:
        return Layout.of(pos, pos, self.window, self.causal)

    def actor_states(self, y: torch.Tensor, pos: torch.Tensor) -> list[torch.Tensor]:
        """Each layer's actor output; they do not depend on the reactor, so sampling
        computes them once per clip."""
        states, layout = [], self.layout(pos)
        for layer in self.layers:
            y = layer.actor(y, layout)
            states.append(y)
        return states

    def forward(self, y: torch.Tensor, x: torch.Tensor, pos: torch.Tensor,
                states: list[torch.Tensor] | None = None) -> torch.Tensor:
        states = states if states is not None else self.actor_states(y, pos)
        layout = self.layout(pos)
        for layer, ys in zip(self.layers, states, strict=True):
            x = layer.reactor(x, ys, layout)
        return x
