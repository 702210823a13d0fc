"""The parts the paper's ablations swap in (used only when a config asks for them):

- `L2Head` ("L2 Loss", paper Tab. 5): the diffusion head's adaLN residual MLP conditioned
  on z alone, regressing the token directly with an L2 loss; sampling returns its
  prediction (deterministic: the same condition gives the same token).
- `ConcatFuse` ("Concatenate Fuse", ReGenNet, paper Tab. 3): per token, the actor's and
  the reactor's embeddings are concatenated along the features, projected back to the
  width, and one transformer (self-attention + MLP per layer, the same causal window
  and position bias as ACF) runs over the result. An ACF layer runs two branches (actor,
  reactor), so the concatenate fuse gets twice ACF's layer count; the results page
  states both parameter counts. Streaming (`Generator.step`) is ACF's alone.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from marrs.model.acf import MLP
from marrs.model.attention import Attention, Layout
from marrs.model.config import GeneratorConfig
from marrs.model.diffloss import FinalLayer, ResBlock


class L2Head(nn.Module):
    def __init__(self, token_dim: int, cond_dim: int, width: int, depth: int):
        super().__init__()
        self.token_dim = token_dim
        self.cond_embed = nn.Linear(cond_dim, width)
        self.input_proj = nn.Linear(cond_dim, width)
        self.blocks = nn.ModuleList(ResBlock(width) for _ in range(depth))
        self.final = FinalLayer(width, token_dim)
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
        for b in self.blocks:
            nn.init.zeros_(b.ada[-1].weight)
            nn.init.zeros_(b.ada[-1].bias)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """Predicted tokens (N, d) for conditions z (N, c)."""
        c = self.cond_embed(z)
        h = self.input_proj(z)
        for b in self.blocks:
            h = b(h, c)
        return self.final(h, c)

    def loss(self, target: torch.Tensor, z: torch.Tensor, batch_mul: int,
             generator: torch.Generator | None) -> torch.Tensor:
        """Mean squared error over tokens (N, d); `batch_mul` and `generator` are unused
        (nothing is sampled)."""
        return F.mse_loss(self(z), target)

    def sample(self, z: torch.Tensor, *, method: str, steps: int, temperature: float,
               generator: torch.Generator | None) -> torch.Tensor:
        return self(z)


class _ConcatLayer(nn.Module):
    def __init__(self, cfg: GeneratorConfig):
        super().__init__()
        w = cfg.width
        self.norm1, self.norm2 = nn.LayerNorm(w), nn.LayerNorm(w)
        self.attn, self.mlp = Attention(w, cfg.heads, cfg.context_tokens), MLP(w, cfg.mlp_ratio)

    def forward(self, h: torch.Tensor, layout: Layout) -> torch.Tensor:
        n = self.norm1(h)
        h = h + self.attn(n, n, layout)
        return h + self.mlp(self.norm2(h))


class ConcatFuse(nn.Module):
    """Same interface as `ACF` (actor_states / forward)."""

    def __init__(self, cfg: GeneratorConfig):
        super().__init__()
        self.merge = nn.Linear(2 * cfg.width, cfg.width)
        self.layers = nn.ModuleList(_ConcatLayer(cfg) for _ in range(2 * cfg.layers))
        self.window, self.causal = cfg.context_tokens, cfg.causal

    def actor_states(self, y: torch.Tensor, pos: torch.Tensor) -> list[torch.Tensor]:
        return [y]  # nothing runs on the actor alone

    def forward(self, y: torch.Tensor | None, x: torch.Tensor, pos: torch.Tensor,
                states: list[torch.Tensor] | None = None) -> torch.Tensor:
        y = states[0] if states is not None else y
        h = self.merge(torch.cat([y, x], -1))
        layout = Layout.of(pos, pos, self.window, self.causal)
        for layer in self.layers:
            h = layer(h, layout)
        return h
