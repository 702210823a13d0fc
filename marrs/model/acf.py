"""Action-Conditioned Fusion (paper Eq. 3-5) for one unit, stacked into layers.

Per layer, pre-norm with residuals:
    actor:   Y' = Y + Attn(Y, Y, Y);            Y' += MLP(Y')             (Eq. 3)
    reactor: X' = X + Attn(X, X, X);            (Eq. 4, X has [MASK] tokens)
             X' += Attn(X', Y', Y');            X' += MLP(X')             (Eq. 5)
The actor branch never reads the reactor. Online (causal) masks: reactor token i sees
reactor tokens <= i and actor tokens <= i; every attention is limited to `window` tokens.

`step` runs the same layers on one new actor token and a few new reactor tokens against
cached keys/values (streaming); it equals the whole-sequence forward on those positions.
"""

from __future__ import annotations

import torch
from torch import nn

from marrs.model.attention import Attention, allowed
from marrs.model.config import GeneratorConfig


class MLP(nn.Sequential):
    def __init__(self, width: int, ratio: float):
        hidden = int(width * ratio)
        super().__init__(nn.Linear(width, hidden), nn.GELU(), nn.Linear(hidden, width))


class KVCache:
    """Keys/values of the last `window` positions of one attention: (B, H, S, dh), (S,)."""

    def __init__(self) -> None:
        self.k: torch.Tensor | None = None
        self.v: torch.Tensor | None = None
        self.pos: torch.Tensor | None = None

    def extended(self, k: torch.Tensor, v: torch.Tensor, pos: torch.Tensor
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        if self.k is None:
            return k, v, pos
        return torch.cat([self.k, k], 2), torch.cat([self.v, v], 2), torch.cat([self.pos, pos])

    def store(self, k: torch.Tensor, v: torch.Tensor, pos: torch.Tensor, window: int) -> None:
        """Keep the last `window` positions (positions are consecutive: slicing suffices)."""
        self.k, self.v, self.pos = k[:, :, -window:], v[:, :, -window:], pos[-window:]

    def nbytes(self) -> int:
        return 0 if self.k is None else 2 * self.k.numel() * self.k.element_size()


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

    def actor(self, y: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        """The actor branch (Eq. 3): y (B, L, w) at token positions pos (L,)."""
        h = self.a_norm1(y)
        y = y + self.a_attn(h, h, pos, pos, allowed(pos, pos, self.window, self.causal))
        return y + self.a_mlp(self.a_norm2(y))

    def reactor(self, x: torch.Tensor, y: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        """The reactor branch (Eq. 4-5) given this layer's actor output y."""
        vis = allowed(pos, pos, self.window, self.causal)
        h = self.r_norm1(x)
        x = x + self.r_self(h, h, pos, pos, vis)
        x = x + self.r_cross(self.r_norm2(x), self.c_norm(y), pos, pos, vis)
        return x + self.r_mlp(self.r_norm3(x))

    def step(self, y: torch.Tensor, y_pos: torch.Tensor, x: torch.Tensor, x_pos: torch.Tensor,
             n_known: int, cache: dict[str, KVCache]) -> tuple[torch.Tensor, torch.Tensor]:
        """New actor tokens y (B, Ly, w) and reactor tokens x (B, Lx, w); the first
        `n_known` of x are final and enter the reactor cache, the rest are queries only."""
        w, c = self.window, self.causal
        h = self.a_norm1(y)
        k, v, kp = cache["actor"].extended(*self.a_attn.project_kv(h), y_pos)
        y = y + self.a_attn.attend(h, k, v, y_pos, kp, allowed(y_pos, kp, w, c))
        cache["actor"].store(k, v, kp, w)
        y = y + self.a_mlp(self.a_norm2(y))
        k, v, kp = cache["cross"].extended(*self.r_cross.project_kv(self.c_norm(y)), y_pos)
        cache["cross"].store(k, v, kp, w + 1)  # the known reactor token i-1 needs actor i-w
        ck, cv, cp = cache["cross"].k, cache["cross"].v, cache["cross"].pos

        h = self.r_norm1(x)
        k, v, kp = cache["reactor"].extended(*self.r_self.project_kv(h), x_pos)
        x = x + self.r_self.attend(h, k, v, x_pos, kp, allowed(x_pos, kp, w, c))
        n_old = kp.numel() - x_pos.numel()
        keep = n_old + n_known
        cache["reactor"].store(k[:, :, :keep], v[:, :, :keep], kp[:keep], w)
        x = x + self.r_cross.attend(self.r_norm2(x), ck, cv, x_pos, cp, allowed(x_pos, cp, w, c))
        x = x + self.r_mlp(self.r_norm3(x))
        return y, x


class ACF(nn.Module):
    """The layer stack of one unit; returns the reactor's fusion embeddings (B, L, w)."""

    def __init__(self, cfg: GeneratorConfig):
        super().__init__()
        self.layers = nn.ModuleList(ACFLayer(cfg) for _ in range(cfg.layers))

    def actor_states(self, y: torch.Tensor, pos: torch.Tensor) -> list[torch.Tensor]:
        """Each layer's actor output; they do not depend on the reactor, so sampling
        computes them once per clip."""
        states = []
        for layer in self.layers:
            y = layer.actor(y, pos)
            states.append(y)
        return states

    def forward(self, y: torch.Tensor, x: torch.Tensor, pos: torch.Tensor,
                states: list[torch.Tensor] | None = None) -> torch.Tensor:
        states = states if states is not None else self.actor_states(y, pos)
        for layer, ys in zip(self.layers, states, strict=True):
            x = layer.reactor(x, ys, pos)
        return x

    def new_cache(self) -> list[dict[str, KVCache]]:
        return [{"actor": KVCache(), "cross": KVCache(), "reactor": KVCache()} for _ in self.layers]

    def step(self, y: torch.Tensor, y_pos: torch.Tensor, x: torch.Tensor, x_pos: torch.Tensor,
             n_known: int, cache: list[dict[str, KVCache]]) -> torch.Tensor:
        for layer, c in zip(self.layers, cache, strict=True):
            y, x = layer.step(y, y_pos, x, x_pos, n_known, c)
        return x
