"""The streaming form of the ACF stacks (`marrs.model.acf`), all units in lockstep.

`StackedACF.step` runs the layers on one new actor token and a few new reactor tokens
against cached keys/values; it equals the whole-sequence forward on those positions.

Body and hands have separate weights but the same shapes, so their layers run as one
batched matmul (`baddbmm` over a leading unit axis G) instead of two: at streaming sizes
(one or two tokens of width 128) a token costs per-op overhead, not arithmetic, and this
halves the op count of `Generator.step`. The weights are stacked once per weight version
(`stacked_acf`); the streaming tests hold the result to the whole-clip forward.

Tensors carry the unit axis first: tokens (G, B, L, w), cached keys/values
(G, B, H, S, dh).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from marrs.model.acf import ACF
from marrs.model.attention import Attention, Layout


class KVCache:
    """Keys/values of the last `window` positions of one attention, all units:
    (G, B, H, S, dh) each, positions (S,) (consecutive: slicing keeps a window)."""

    def __init__(self) -> None:
        self.k: torch.Tensor | None = None
        self.v: torch.Tensor | None = None
        self.pos: torch.Tensor | None = None

    def extended(self, k: torch.Tensor, v: torch.Tensor, pos: torch.Tensor
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        if self.k is None:
            return k, v, pos
        return torch.cat([self.k, k], -2), torch.cat([self.v, v], -2), torch.cat([self.pos, pos])

    def store(self, k: torch.Tensor, v: torch.Tensor, pos: torch.Tensor, window: int) -> None:
        self.k, self.v, self.pos = k[..., -window:, :], v[..., -window:, :], pos[-window:]

    def nbytes(self) -> int:
        return 0 if self.k is None else 2 * self.k.numel() * self.k.element_size()


class StepLayout(NamedTuple):
    """The positions of one streaming step and the three attention layouts they give;
    the same for every layer and unit, so computed once per step."""

    y_pos: torch.Tensor  # new actor positions
    x_pos: torch.Tensor  # new reactor positions
    actor: Layout  # actor queries over cached + new actor keys
    reactor: Layout  # reactor queries over cached + new reactor keys
    cross: Layout  # reactor queries over the actor keys kept for cross-attention

    @staticmethod
    def of(cache: dict[str, KVCache], y_pos: torch.Tensor, x_pos: torch.Tensor,
           window: int, causal: bool) -> StepLayout:
        """Mirrors the cache updates of `_Layer.step`, from the positions alone."""
        def grown(c: KVCache, new: torch.Tensor) -> torch.Tensor:
            return new if c.pos is None else torch.cat([c.pos, new])

        lay = lambda q, k: Layout.of(q, k, window, causal)  # noqa: E731
        return StepLayout(y_pos, x_pos, lay(y_pos, grown(cache["actor"], y_pos)),
                          lay(x_pos, grown(cache["reactor"], x_pos)),
                          lay(x_pos, grown(cache["cross"], y_pos)[-(window + 1):]))


def _linear(mods: list[nn.Linear]) -> tuple[torch.Tensor, torch.Tensor]:
    """(G, in, out) weights and (G, 1, out) biases of G same-shaped Linears."""
    return torch.stack([m.weight.t() for m in mods]), torch.stack([m.bias for m in mods])[:, None]


def _apply(wb: tuple[torch.Tensor, torch.Tensor], x: torch.Tensor) -> torch.Tensor:
    """x (G, B, L, in) -> (G, B, L, out)."""
    g, b, n, k = x.shape
    return torch.baddbmm(wb[1], x.reshape(g, b * n, k), wb[0]).view(g, b, n, -1)


class _Norm:
    def __init__(self, mods: list[nn.LayerNorm]):
        self.w = torch.stack([m.weight for m in mods])[:, None, None]
        self.b = torch.stack([m.bias for m in mods])[:, None, None]
        self.eps = mods[0].eps

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return torch.addcmul(self.b, F.layer_norm(x, x.shape[-1:], eps=self.eps), self.w)


class _MLP:
    def __init__(self, mods: list[nn.Sequential]):
        self.fc1, self.fc2 = _linear([m[0] for m in mods]), _linear([m[2] for m in mods])

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return _apply(self.fc2, F.gelu(_apply(self.fc1, x)))


class _Attention:
    def __init__(self, mods: list[Attention]):
        self.heads, self.scale = mods[0].heads, mods[0].scale
        self.q, self.kv, self.proj = (_linear([getattr(m, n) for m in mods]) for n in ("q", "kv", "proj"))
        self.rel_bias = torch.stack([m.rel_bias for m in mods])  # (G, H, 2m+1)

    def project_kv(self, ctx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(G, B, S, w) -> k, v each (G, B, H, S, dh)."""
        g, b, s, w = ctx.shape
        k, v = _apply(self.kv, ctx).view(g, b, s, 2, self.heads, w // self.heads).permute(3, 0, 1, 4, 2, 5)
        return k, v

    def attend(self, x: torch.Tensor, k: torch.Tensor, v: torch.Tensor, layout: Layout) -> torch.Tensor:
        g, b, lq, w = x.shape
        q = _apply(self.q, x).view(g, b, lq, self.heads, -1).transpose(2, 3)  # (G, B, H, Lq, dh)
        bias = (self.rel_bias[:, :, layout.index] + layout.hidden.to(q.dtype))[:, None]  # (G, 1, H, Lq, Lk)
        att = torch.matmul(q, k.transpose(-1, -2)).mul_(self.scale).add_(bias).softmax(-1)
        out = torch.matmul(att, v).transpose(2, 3).reshape(g, b, lq, w)
        return _apply(self.proj, out)


class _Layer:
    def __init__(self, layers: list):
        names = ("a_norm1", "a_norm2", "r_norm1", "r_norm2", "r_norm3", "c_norm")
        for n in names:
            setattr(self, n, _Norm([getattr(m, n) for m in layers]))
        for n in ("a_attn", "r_self", "r_cross"):
            setattr(self, n, _Attention([getattr(m, n) for m in layers]))
        self.a_mlp, self.r_mlp = _MLP([m.a_mlp for m in layers]), _MLP([m.r_mlp for m in layers])
        self.window = layers[0].window

    def step(self, y: torch.Tensor, x: torch.Tensor, n_known: int, cache: dict[str, KVCache],
             step: StepLayout) -> tuple[torch.Tensor, torch.Tensor]:
        """New actor tokens y (G, B, Ly, w) and reactor tokens x (G, B, Lx, w); the first
        `n_known` of x are final and enter the reactor cache, the rest are queries only."""
        w = self.window
        h = self.a_norm1(y)
        k, v, kp = cache["actor"].extended(*self.a_attn.project_kv(h), step.y_pos)
        y = y + self.a_attn.attend(h, k, v, step.actor)
        cache["actor"].store(k, v, kp, w)
        y = y + self.a_mlp(self.a_norm2(y))
        k, v, kp = cache["cross"].extended(*self.r_cross.project_kv(self.c_norm(y)), step.y_pos)
        cache["cross"].store(k, v, kp, w + 1)  # the known reactor token i-1 needs actor i-w
        ck, cv = cache["cross"].k, cache["cross"].v

        h = self.r_norm1(x)
        k, v, kp = cache["reactor"].extended(*self.r_self.project_kv(h), step.x_pos)
        x = x + self.r_self.attend(h, k, v, step.reactor)
        keep = kp.numel() - step.x_pos.numel() + n_known
        cache["reactor"].store(k[..., :keep, :], v[..., :keep, :], kp[:keep], w)
        x = x + self.r_cross.attend(self.r_norm2(x), ck, cv, step.cross)
        x = x + self.r_mlp(self.r_norm3(x))
        return y, x


class StreamCache(list):
    """Per layer, the {"actor", "cross", "reactor"} caches of one stream, and the stacked
    weights they were made with (taken once per stream, not checked on every step)."""

    def __init__(self, layers: list[dict[str, KVCache]], acf: StackedACF):
        super().__init__(layers)
        self.acf = acf


class StackedACF:
    """G units' ACF stacks as one; inference only (weights are detached copies)."""

    def __init__(self, stacks: list[ACF]):
        with torch.no_grad():
            self.layers = [_Layer(list(ls)) for ls in zip(*(s.layers for s in stacks), strict=True)]
        self.window, self.causal = stacks[0].window, stacks[0].causal

    def new_cache(self) -> StreamCache:
        return StreamCache([{"actor": KVCache(), "cross": KVCache(), "reactor": KVCache()}
                            for _ in self.layers], self)

    def step(self, y: torch.Tensor, x: torch.Tensor, n_known: int, cache: list[dict[str, KVCache]],
             step: StepLayout) -> torch.Tensor:
        for layer, c in zip(self.layers, cache, strict=True):
            y, x = layer.step(y, x, n_known, c, step)
        return x


def stacked_acf(owner: nn.Module, stacks: list[ACF]) -> StackedACF:
    """The stacks' StackedACF, cached on `owner` until any of their weights changes (the
    key holds every parameter's storage address and in-place version)."""
    key = tuple((p.data_ptr(), p._version) for s in stacks for p in s.parameters())
    hit = getattr(owner, "_stacked_acf", None)
    if hit is None or hit[0] != key:
        hit = (key, StackedACF(stacks))
        owner._stacked_acf = hit
    return hit[1]
