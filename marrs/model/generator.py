"""The masked autoregressive reaction generator (paper Fig. 2b), in named stages:

    embed -> mask -> ACF per unit (Eq. 3-5) -> AUM (Eq. 6-9) -> diffusion loss per unit (Eq. 11)

Tokens in and out are the UD-VAE's normalised latents, (B, L, d) per unit. `forward`
returns (output, loss) like nanoGPT; `step` is the streaming form of `fuse` for one new
token against cached keys/values.

Anticipation (`condition = "past"`): the actor's embedded tokens are shifted one position
later, a learned start embedding in front, so position t holds the actor's token t - 1.
Every attention, mask and cache stays as it is; reactor token t then depends on actor
tokens < t only.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from marrs.model.ablations import ConcatFuse, L2Head
from marrs.model.acf import ACF
from marrs.model.acf_stream import (
    StackedACF,
    StepGeometry,
    StreamCache,
    apply_stacked,
    stack_linears,
)
from marrs.model.aum import AUM
from marrs.model.config import UNITS, GeneratorConfig
from marrs.model.diffloss import DiffusionHead
from marrs.model.errors import ConfigError
from marrs.model.masking import training_mask
from marrs.model.weights_cache import cached

Tokens = dict[str, torch.Tensor]  # unit -> (B, L, d)
StepPlan = tuple[StepGeometry, list[dict[str, torch.Tensor]]]  # `StackedACF.plan`


class GeneratorOutput(NamedTuple):
    z: Tokens  # unit -> (B, L, w): conditions for the diffusion heads
    mask: torch.Tensor  # (B, L) bool, True = masked
    losses: dict[str, torch.Tensor]  # unit -> diffusion loss on the masked tokens


class Generator(nn.Module):
    def __init__(self, cfg: GeneratorConfig, units: tuple[str, ...] = UNITS):
        super().__init__()
        self.cfg, self.units = cfg, units
        d, w = cfg.token_dim, cfg.width
        self.actor_in = nn.ModuleDict({u: nn.Linear(d, w) for u in self.units})
        self.reactor_in = nn.ModuleDict({u: nn.Linear(d, w) for u in self.units})
        self.mask_token = nn.ParameterDict({u: nn.Parameter(torch.zeros(w)) for u in self.units})
        self.lead = int(cfg.condition == "past")  # reactor tokens ahead of the actor's
        if self.lead:  # what position 0 holds in place of an actor token
            self.actor_start = nn.ParameterDict({u: nn.Parameter(torch.zeros(w)) for u in self.units})
        fuse = ACF if cfg.fuse == "acf" else ConcatFuse
        self.acf = nn.ModuleDict({u: fuse(cfg) for u in self.units})
        for m in [*self.actor_in.values(), *self.reactor_in.values(), *self.acf.modules()]:
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
        for p in [*self.mask_token.values(), *(self.actor_start.values() if self.lead else ())]:
            nn.init.normal_(p, std=0.02)
        # One unit (no unit division) has nothing to modulate it: LN alone, as AUM "none".
        self.aum = AUM(w, cfg.aum) if len(units) == 2 else nn.LayerNorm(w, elementwise_affine=False)
        self.heads = nn.ModuleDict({u: DiffusionHead(d, w, cfg.head_width, cfg.head_depth, cfg.diffusion_steps)
                                    if cfg.head == "diffusion" else L2Head(d, w, cfg.head_width, cfg.head_depth)
                                    for u in self.units})

    def _reactor_embed(self, unit: str, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        h = self.reactor_in[unit](x)
        return torch.where(mask[..., None], self.mask_token[unit].to(h.dtype), h)

    def _actor_embed(self, unit: str, y: torch.Tensor) -> torch.Tensor:
        """Actor tokens (B, L, d) -> the embeddings (B, L, w) that condition reactor
        positions 0..L-1: token t at t, or (anticipation) token t - 1, the start at 0."""
        h = self.actor_in[unit](y)
        if not self.lead:
            return h
        start = self.actor_start[unit].to(h.dtype).expand(h.shape[0], 1, -1)
        return torch.cat([start, h[:, :-1]], 1)

    def actor_states(self, actor: Tokens) -> dict[str, list[torch.Tensor]]:
        """Per unit, each ACF layer's actor output (B, L, w); reusable across sampling steps."""
        first = actor[self.units[0]]
        pos = torch.arange(first.shape[1], device=first.device)
        return {u: self.acf[u].actor_states(self._actor_embed(u, actor[u]), pos) for u in self.units}

    def fuse(self, actor: Tokens, reactor: Tokens, mask: torch.Tensor,
             states: dict[str, list[torch.Tensor]] | None = None) -> Tokens:
        """Conditions z (B, L, w) for every reactor position; masked tokens' values unused.
        `states` (from `actor_states`, sliced to L) skips the actor branch."""
        length = mask.shape[1]
        pos = torch.arange(length, device=mask.device)
        fused = {u: self.acf[u](None if states else self._actor_embed(u, actor[u]),
                                self._reactor_embed(u, reactor[u], mask), pos,
                                states[u] if states else None)
                 for u in self.units}
        return self._modulate(fused)

    def _modulate(self, fused: Tokens) -> Tokens:
        if len(self.units) == 1:
            return {u: self.aum(x) for u, x in fused.items()}
        body, hands = self.aum(fused["body"], fused["hands"])
        return {"body": body, "hands": hands}

    def forward(self, actor: Tokens, reactor: Tokens, mask: torch.Tensor | None = None,
                generator: torch.Generator | None = None) -> tuple[GeneratorOutput, torch.Tensor]:
        b, length, _ = actor[self.units[0]].shape
        if mask is None:
            mask = training_mask(b, length, self.cfg, generator, actor[self.units[0]].device)
        z = self.fuse(actor, reactor, mask)
        losses = {u: self.heads[u].loss(reactor[u][mask], z[u][mask], self.cfg.batch_mul, generator)
                  for u in self.units}
        return GeneratorOutput(z, mask, losses), sum(losses.values())

    # -- streaming -------------------------------------------------------------------------
    def _stacked(self):
        if self.cfg.fuse != "acf":
            raise ConfigError(f"streaming runs ACF only; this generator has fuse={self.cfg.fuse!r} "
                              "(an ablation): sample it whole-clip with marrs.model.sampling")
        stacks = [self.acf[u] for u in self.units]
        return cached(self, "acf", stacks, lambda: StackedACF(stacks))

    def new_cache(self) -> StreamCache:
        """A stream's caches, holding the weights as they are now (a stream started before
        the weights change keeps the old ones; start a new cache to see the new)."""
        return self._stacked().new_cache(self._stacked_embed())

    def _stacked_embed(self) -> StreamEmbed:
        def build() -> StreamEmbed:
            stack = lambda p: torch.stack([p[u] for u in self.units])[:, None, None]  # noqa: E731
            return StreamEmbed(stack_linears([self.actor_in[u] for u in self.units]),
                               stack_linears([self.reactor_in[u] for u in self.units]),
                               stack(self.mask_token), stack(self.actor_start) if self.lead else None,
                               self._stacked_aum())

        mods = [self.actor_in, self.reactor_in, self.mask_token, self.aum, *([self.actor_start] if self.lead else [])]
        return cached(self, "embed", mods, build)

    def whole_clip(self, actor: Tokens) -> WholeClip | None:
        """The stacked (all units in lockstep, folded) fuse for sampling whole clips of these
        actor tokens (B, L, d), the actor branch run once; None for the concatenate fuse
        (sample it with `fuse`)."""
        return WholeClip(self, actor) if self.cfg.fuse == "acf" else None

    def _modulate_stacked(self, fused: torch.Tensor, e: StreamEmbed) -> Tokens:
        """AUM on the units' fusion embeddings (G, ..., w)."""
        if e.aum is None:
            return self._modulate(dict(zip(self.units, fused.unbind(0), strict=True)))
        w, b, eps = e.aum
        src = fused.flip(0).reshape(fused.shape[0], -1, fused.shape[-1])  # unit g from unit 1 - g
        scale, shift = torch.baddbmm(b, src, w).view(*fused.shape[:-1], -1).chunk(2, -1)
        out = torch.addcmul(shift, F.layer_norm(fused, fused.shape[-1:], eps=eps), scale)
        return dict(zip(self.units, out.unbind(0), strict=True))

    def _stacked_aum(self) -> tuple[torch.Tensor, torch.Tensor, float] | None:
        """AUM "both" as one matmul for both units: unit g is modulated by the other one,
        (1 + scale) * LN(x) + shift with the 1 folded into the scale's bias. None for the
        other modes (they run as modules)."""
        if self.units != UNITS or self.cfg.aum != "both":
            return None
        mods = [self.aum.hands_to_body.to_scale_shift, self.aum.body_to_hands.to_scale_shift]  # per target
        w, b = stack_linears(mods)
        b = b.clone()
        b[..., : b.shape[-1] // 2] += 1.0  # the scale half (chunk order: scale, shift)
        return w, b, self.aum.norm_body.eps

    def step_plan(self, cache: StreamCache, pos: int, known_prev: bool, batch: int,
                  device: torch.device) -> StepPlan:
        """The geometry and attention biases of `step` at `pos` (with or without the
        reactor's token at pos - 1); computed by `step` unless given."""
        x_pos = tuple(range(pos - known_prev, pos + 1))
        return cache.acf.plan(cache, (pos,), x_pos, len(x_pos) - 1, batch, device)

    def step(self, cache: StreamCache, actor: Tokens | None, pos: int, reactor_prev: Tokens | None,
             batch: int = 1, plan: StepPlan | None = None) -> Tokens:
        """Conditions (B, w) for the masked reactor token at `pos`, given the actor token that
        conditions it, (B, d): the actor's token at pos, or with anticipation at pos - 1
        (None at pos 0: the start embedding, for `batch` streams); and the reactor's
        now-known token at pos - 1 (B, d) or None."""
        e: StreamEmbed = cache.embed
        if actor is None:
            if not self.lead or pos != 0:
                raise ValueError(f"an actor token is needed at position {pos} "
                                 f"(condition {self.cfg.condition!r})")
            y = e.start.expand(-1, batch, -1, -1)
        else:
            y = apply_stacked(e.actor_in, torch.stack([actor[u] for u in self.units])[:, :, None])  # (G, B, 1, w)
        m = e.mask.to(y.dtype).expand(-1, y.shape[1], -1, -1)
        x = m if reactor_prev is None else torch.cat(
            [apply_stacked(e.reactor_in, torch.stack([reactor_prev[u] for u in self.units])[:, :, None]), m], 2)
        plan = plan or self.step_plan(cache, pos, reactor_prev is not None, y.shape[1], y.device)
        geo = plan[0]
        fused = cache.acf.step(y, x, geo.n_known, cache, geo.y_pos, geo.x_pos, plan)[:, :, -1]  # (G, B, w)
        return self._modulate_stacked(fused, e)


class StreamEmbed(NamedTuple):
    """A stream's token embeddings, all units stacked (G first)."""

    actor_in: tuple[torch.Tensor, torch.Tensor]
    reactor_in: tuple[torch.Tensor, torch.Tensor]
    mask: torch.Tensor  # (G, 1, 1, w)
    start: torch.Tensor | None  # (G, 1, 1, w): anticipation's start embedding
    aum: tuple[torch.Tensor, torch.Tensor, float] | None  # `Generator._stacked_aum`


class WholeClip:
    """`Generator.fuse` for sampling whole clips with the stacked, folded weights of the
    streaming step (`acf_stream`): the actor branch once per clip, then per call the
    reactor branch of all units in lockstep. Weights as they are at construction."""

    def __init__(self, gen: Generator, actor: Tokens):
        self.gen, self.acf, self.e = gen, gen._stacked(), gen._stacked_embed()
        y = apply_stacked(self.e.actor_in, torch.stack([actor[u] for u in gen.units]))  # (G, B, L, w)
        if gen.lead:  # anticipation: position t holds the actor's token t - 1
            y = torch.cat([self.e.start.expand(-1, y.shape[1], -1, -1).to(y.dtype), y[:, :, :-1]], 2)
        self.ckvs = self.acf.actor_whole(y)

    def fuse(self, reactor: Tokens, mask: torch.Tensor) -> Tokens:
        """Conditions z (B, L', w) for reactor positions 0..L'-1 (L' = mask's length, at
        most the clip's; a causal model's first L' positions need nothing later)."""
        n = mask.shape[1]
        if n < self.ckvs[0].shape[-2] and not self.gen.cfg.causal:
            raise ValueError("a non-causal model's positions depend on the whole clip: fuse all of it")
        x = apply_stacked(self.e.reactor_in, torch.stack([reactor[u][:, :n] for u in self.gen.units]))
        x = torch.where(mask[None, ..., None], self.e.mask.to(x.dtype), x)
        fused = self.acf.reactor_whole(x, [c[..., :n, :] for c in self.ckvs])
        return self.gen._modulate_stacked(fused, self.e)
