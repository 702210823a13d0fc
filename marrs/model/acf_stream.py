"""The streaming form of the ACF stacks (`marrs.model.acf`), all units in lockstep.

`StackedACF.step` runs the layers on one new actor token and a few new reactor tokens
against cached keys/values; it equals the whole-sequence forward on those positions.

At streaming sizes (one or two tokens of width 128) a token costs per-op overhead, not
arithmetic, so the weights are rearranged once per stream (`stacked_acf`) to need few ops:
- body and hands have separate weights but the same shapes: their layers run as one
  batched matmul (`baddbmm` over a leading unit axis G) instead of two;
- every LayerNorm feeds linears only, so its affine is folded into them
  (LN(x) w + b) W + c = LN0(x) (diag(w) W) + (b W + c), leaving a plain normalisation;
- a self-attention's query and key/value projections are one matmul, the softmax scale
  is folded into the query weights;
- the attention geometry (relative-position bias and band mask, per layer) depends on
  the step's positions relative to each other only: it is computed once per geometry and
  kept (in the steady state of a stream every step has the same one).
The streaming tests hold the result to the whole-clip forward (float tolerance: the
folded weights round differently).

Tensors carry the unit axis first: tokens (G, B, L, w), cached keys and values together
(2, G, B, H, S, dh).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from marrs.model.acf import ACF
from marrs.model.attention import Layout

Linear = tuple[torch.Tensor, torch.Tensor]  # (G, in, out) weights, (G, 1, out) biases


class KVCache:
    """Keys and values of the last `size` positions of one attention, all units: kv
    (2, G, B, H, size, dh) and their positions. It starts full of placeholder slots (zero
    keys and values at position `EMPTY`, which every query's band mask hides), so its
    shape never changes and every step of a stream after the first has the same shapes
    (what lets `marrs.model.capture` run the step as one captured graph)."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.kv: torch.Tensor | None = None  # made at the first keys (their shape)
        self.pos: tuple[int, ...] = (EMPTY,) * size

    def extended(self, kv: torch.Tensor) -> torch.Tensor:
        if self.kv is None:  # the placeholders, shaped like the first keys
            self.kv = kv.new_zeros(kv.shape[:-2] + (self.size, kv.shape[-1]))
        return torch.cat([self.kv, kv], -2)

    def store(self, kv: torch.Tensor, pos: tuple[int, ...]) -> None:
        """Keep the last len(pos) of kv, whose positions those are."""
        self.kv, self.pos = kv[..., kv.shape[-2] - len(pos):, :], pos

    def nbytes(self) -> int:
        return 0 if self.kv is None else self.kv.numel() * self.kv.element_size()


EMPTY = -(10 ** 9)  # a placeholder slot's position: further than any window from every query


def stack_linears(mods: list[nn.Linear]) -> Linear:
    return torch.stack([m.weight.t() for m in mods]), torch.stack([m.bias for m in mods])[:, None]


def _fold_norm(norms: list[nn.LayerNorm], lin: Linear) -> Linear:
    """The linear applied to LN(x) w + b as one applied to the plain LN(x)."""
    w = torch.stack([n.weight for n in norms])  # (G, in)
    b = torch.stack([n.bias for n in norms])[:, None]  # (G, 1, in)
    return (w[:, :, None] * lin[0]).contiguous(), torch.baddbmm(lin[1], b, lin[0])


def _cat(*lins: Linear) -> Linear:
    return torch.cat([x[0] for x in lins], -1).contiguous(), torch.cat([x[1] for x in lins], -1).contiguous()


def _scaled(lin: Linear, s: float) -> Linear:
    return lin[0] * s, lin[1] * s


def apply_stacked(wb: Linear, x: torch.Tensor) -> torch.Tensor:
    """x (G, B, L, in) -> (G, B, L, out)."""
    g, b, n, k = x.shape
    return torch.baddbmm(wb[1], x.reshape(g, b * n, k), wb[0]).view(g, b, n, -1)


def _residual(x: torch.Tensor, wb: Linear, h: torch.Tensor) -> torch.Tensor:
    """x + h W + c for x (G, B, L, out), h (G, B, L, in)."""
    g, b, n, k = h.shape
    return torch.baddbmm(x.reshape(g, b * n, -1), h.reshape(g, b * n, k), wb[0]).view(x.shape).add_(wb[1][:, None])


class _Layer:
    """One layer of every unit, folded (see the module's docstring)."""

    def __init__(self, layers: list, heads: int):
        self.heads, self.window = heads, layers[0].window
        self.eps = {n: getattr(layers[0], n).eps for n in ("a_norm1", "a_norm2", "r_norm1", "r_norm2",
                                                            "r_norm3", "c_norm")}
        norms = lambda n: [getattr(m, n) for m in layers]  # noqa: E731
        lin = lambda path: stack_linears([m.get_submodule(path) for m in layers])  # noqa: E731
        scale = layers[0].a_attn.scale
        self.a_qkv = _fold_norm(norms("a_norm1"), _cat(_scaled(lin("a_attn.q"), scale), lin("a_attn.kv")))
        self.a_proj = lin("a_attn.proj")
        self.a_fc1 = _fold_norm(norms("a_norm2"), lin("a_mlp.0"))
        self.a_fc2 = lin("a_mlp.2")
        self.r_qkv = _fold_norm(norms("r_norm1"), _cat(_scaled(lin("r_self.q"), scale), lin("r_self.kv")))
        self.r_proj = lin("r_self.proj")
        self.c_q = _fold_norm(norms("r_norm2"), _scaled(lin("r_cross.q"), scale))
        self.c_kv = _fold_norm(norms("c_norm"), lin("r_cross.kv"))
        self.c_proj = lin("r_cross.proj")
        self.r_fc1 = _fold_norm(norms("r_norm3"), lin("r_mlp.0"))
        self.r_fc2 = lin("r_mlp.2")
        self.rel_bias = {n: torch.stack([getattr(m, n).rel_bias for m in layers])
                         for n in ("a_attn", "r_self", "r_cross")}  # (G, H, 2m+1)

    def _ln(self, x: torch.Tensor, name: str) -> torch.Tensor:
        return F.layer_norm(x, x.shape[-1:], eps=self.eps[name])

    def _split(self, t: torch.Tensor, parts: int) -> torch.Tensor:
        """(G, B, L, parts * w) -> (parts, G, B, H, L, dh)."""
        g, b, n, _ = t.shape
        return t.view(g, b, n, parts, self.heads, -1).permute(3, 0, 1, 4, 2, 5)

    def bias(self, name: str, layout: Layout, batch: int) -> torch.Tensor:
        """(G * B * H, Lq, Lk): relative-position bias plus band mask, per unit and head."""
        rb = self.rel_bias[name]
        bias = rb[:, :, layout.index] + layout.hidden.to(rb.dtype)  # (G, H, Lq, Lk)
        g, h, lq, lk = bias.shape
        return bias[:, None].expand(g, batch, h, lq, lk).reshape(g * batch * h, lq, lk).contiguous()

    @staticmethod
    def _attend(q: torch.Tensor, kv: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        """q (G, B, H, Lq, dh), kv (2, G, B, H, Lk, dh) -> (G, B, Lq, H * dh)."""
        g, b, h, lq, dh = q.shape
        k, v = kv.reshape(2, g * b * h, -1, dh).unbind(0)
        att = torch.baddbmm(bias, q.reshape(g * b * h, lq, dh), k.mT).softmax(-1)
        return torch.bmm(att, v).view(g, b, h, lq, dh).transpose(2, 3).reshape(g, b, lq, h * dh)

    def _self_attn(self, x: torch.Tensor, qkv: Linear, proj: Linear, norm: str, cache: KVCache | None,
                   bias: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x + SelfAttn(LN(x)) over the cached and the new keys; also the keys/values."""
        t = self._split(apply_stacked(qkv, self._ln(x, norm)), 3)
        kv = t[1:] if cache is None else cache.extended(t[1:])
        return _residual(x, proj, self._attend(t[0], kv, bias)), kv

    def actor(self, y: torch.Tensor, bias: torch.Tensor, cache: KVCache | None = None,
              keys: tuple[int, ...] = ()) -> tuple[torch.Tensor, torch.Tensor]:
        """The actor branch (Eq. 3) on y (G, B, L, w) -> (y', the cross-attention's keys and
        values of y'); with a cache, it keeps the last len(keys) keys, at positions `keys`."""
        y, kv = self._self_attn(y, self.a_qkv, self.a_proj, "a_norm1", cache, bias)
        if cache is not None:
            cache.store(kv, keys)
        y = _residual(y, self.a_fc2, F.gelu(apply_stacked(self.a_fc1, self._ln(y, "a_norm2"))))
        return y, self._split(apply_stacked(self.c_kv, self._ln(y, "c_norm")), 2)

    def reactor_rest(self, x: torch.Tensor, ckv: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        """The reactor branch after its self-attention: cross-attention to ckv, MLP."""
        q = self._split(apply_stacked(self.c_q, self._ln(x, "r_norm2")), 1)[0]
        x = _residual(x, self.c_proj, self._attend(q, ckv, bias))
        return _residual(x, self.r_fc2, F.gelu(apply_stacked(self.r_fc1, self._ln(x, "r_norm3"))))

    def reactor(self, x: torch.Tensor, ckv: torch.Tensor, biases: dict[str, torch.Tensor]) -> torch.Tensor:
        """The reactor branch (Eq. 4-5) on a whole sequence x (G, B, L, w)."""
        x, _ = self._self_attn(x, self.r_qkv, self.r_proj, "r_norm1", None, biases["r_self"])
        return self.reactor_rest(x, ckv, biases["r_cross"])

    def step(self, y: torch.Tensor, x: torch.Tensor, cache: dict[str, KVCache], geo: StepGeometry,
             biases: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """New actor tokens y (G, B, Ly, w) and reactor tokens x (G, B, Lx, w); the first
        `geo.n_known` of x are final and enter the reactor cache, the rest are queries only."""
        y, ckv = self.actor(y, biases["a_attn"], cache["actor"], geo.actor_kept)
        cache["cross"].store(cache["cross"].extended(ckv), geo.cross_keys)
        x, kv = self._self_attn(x, self.r_qkv, self.r_proj, "r_norm1", cache["reactor"], biases["r_self"])
        cache["reactor"].store(kv[..., :geo.reactor_known, :], geo.reactor_kept)
        return y, self.reactor_rest(x, cache["cross"].kv, biases["r_cross"])


class StepGeometry:
    """The positions of one streaming step: queries and, per attention, the keys after
    this step's tokens join the caches, and the positions each cache keeps after it (the
    last `window` actor and known reactor keys; `window + 1` for the cross-attention,
    whose known reactor token i-1 needs actor token i-w)."""

    def __init__(self, cache: dict[str, KVCache], y_pos: tuple[int, ...], x_pos: tuple[int, ...],
                 n_known: int, window: int):
        self.y_pos, self.x_pos, self.n_known = y_pos, x_pos, n_known
        self.actor_keys = cache["actor"].pos + y_pos
        self.reactor_keys = cache["reactor"].pos + x_pos
        self.cross_keys = (cache["cross"].pos + y_pos)[-(window + 1):]
        self.actor_kept = self.actor_keys[-window:]
        self.reactor_known = len(self.reactor_keys) - len(x_pos) + n_known
        self.reactor_kept = self.reactor_keys[:self.reactor_known][-window:]
        p = x_pos[-1]
        self.key = tuple(tuple(q - p for q in ps) for ps in (y_pos, x_pos, self.actor_keys,
                                                              self.reactor_keys, self.cross_keys))


class StreamCache(list):
    """Per layer, the {"actor", "cross", "reactor"} caches of one stream, and the stacked
    weights they were made with (taken once per stream, not checked on every step);
    `embed` holds whatever else of the weights the stream's owner stacks with them."""

    def __init__(self, layers: list[dict[str, KVCache]], acf: StackedACF, embed: object = None):
        super().__init__(layers)
        self.acf, self.embed = acf, embed

    NAMES = ("actor", "cross", "reactor")

    def tensors(self) -> list[torch.Tensor | None]:
        """Every cache's keys/values, layer by layer (None before the first step)."""
        return [c[n].kv for c in self for n in self.NAMES]

    def load(self, kvs: list[torch.Tensor], geo: StepGeometry) -> None:
        """Take the keys/values a step computed outside (`tensors()` order) and the
        positions its geometry says the caches keep."""
        pos = dict(zip(self.NAMES, (geo.actor_kept, geo.cross_keys, geo.reactor_kept), strict=True))
        it = iter(kvs)
        for c in self:
            for n in self.NAMES:
                c[n].kv, c[n].pos = next(it), pos[n]


class StackedACF:
    """G units' ACF stacks as one; inference only (weights are detached copies)."""

    def __init__(self, stacks: list[ACF]):
        with torch.no_grad():
            heads = stacks[0].layers[0].a_attn.heads
            self.layers = [_Layer(list(ls), heads) for ls in zip(*(s.layers for s in stacks), strict=True)]
        self.window, self.causal = stacks[0].window, stacks[0].causal
        self._biases: dict[tuple, list[dict[str, torch.Tensor]]] = {}

    def new_cache(self, embed: object = None) -> StreamCache:
        w = self.window
        return StreamCache([{"actor": KVCache(w), "cross": KVCache(w + 1), "reactor": KVCache(w)}
                            for _ in self.layers], self, embed)

    def biases(self, geo: StepGeometry | int, batch: int, device: torch.device) -> list[dict[str, torch.Tensor]]:
        """Per layer, each attention's bias + mask for a step's geometry, or (an int L) for
        whole sequences of L tokens; kept: a stream has a handful of geometries (the steady
        state one), whole-clip sampling a few lengths."""
        key = (geo if isinstance(geo, int) else geo.key, batch, device)
        hit = self._biases.get(key)
        if hit is None:
            t = lambda ps: torch.tensor(ps, device=device)  # noqa: E731
            lay = lambda q, k: Layout.of(t(q), t(k), self.window, self.causal)  # noqa: E731
            if isinstance(geo, int):
                every = lay(range(geo), range(geo))
                layouts = {"a_attn": every, "r_self": every, "r_cross": every}
            else:
                layouts = {"a_attn": lay(geo.y_pos, geo.actor_keys), "r_self": lay(geo.x_pos, geo.reactor_keys),
                           "r_cross": lay(geo.x_pos, geo.cross_keys)}
            with torch.no_grad():
                hit = [{n: layer.bias(n, lo, batch) for n, lo in layouts.items()} for layer in self.layers]
            if len(self._biases) > 256:  # geometries are few; bound it anyway
                self._biases.clear()
            self._biases[key] = hit
        return hit

    def actor_whole(self, y: torch.Tensor) -> list[torch.Tensor]:
        """The actor branch over whole sequences y (G, B, L, w): per layer, the reactor's
        cross-attention keys and values (2, G, B, H, L, dh). They do not depend on the
        reactor, so sampling computes them once per clip; a causal model's first L' of
        them are those of the clip's first L' tokens."""
        out, biases = [], self.biases(int(y.shape[2]), int(y.shape[1]), y.device)  # ints, also when traced
        for layer, b in zip(self.layers, biases, strict=True):
            y, ckv = layer.actor(y, b["a_attn"])
            out.append(ckv)
        return out

    def reactor_whole(self, x: torch.Tensor, ckvs: list[torch.Tensor]) -> torch.Tensor:
        """The reactor branch over whole sequences x (G, B, L, w) given `actor_whole`'s keys
        and values of the same L positions -> fusion embeddings (G, B, L, w)."""
        biases = self.biases(int(x.shape[2]), int(x.shape[1]), x.device)
        for layer, ckv, b in zip(self.layers, ckvs, biases, strict=True):
            x = layer.reactor(x, ckv, b)
        return x

    def plan(self, cache: StreamCache, y_pos: tuple[int, ...], x_pos: tuple[int, ...], n_known: int,
             batch: int, device: torch.device) -> tuple[StepGeometry, list[dict[str, torch.Tensor]]]:
        """A step's geometry and its attention biases (kept per geometry)."""
        geo = StepGeometry(cache[0], y_pos, x_pos, n_known, self.window)
        return geo, self.biases(geo, batch, device)

    def step(self, y: torch.Tensor, x: torch.Tensor, n_known: int, cache: StreamCache,
             y_pos: tuple[int, ...], x_pos: tuple[int, ...],
             plan: tuple[StepGeometry, list[dict[str, torch.Tensor]]] | None = None) -> torch.Tensor:
        geo, biases = plan or self.plan(cache, y_pos, x_pos, n_known, y.shape[1], y.device)
        for layer, c, b in zip(self.layers, cache, biases, strict=True):
            y, x = layer.step(y, x, c, geo, b)
        return x
