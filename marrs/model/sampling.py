"""Offline sampling of whole clips.

- `sample_offline`: MAR's loop (the paper's Inference section): all reactor tokens start
  masked; over T iterations, in a random order fixed per sample, the number still masked
  after iteration k is floor(L cos(pi/2 (k+1)/T)) (at least one revealed per iteration).
- `sample_causal`: left to right, one token per step, each with its past known and itself
  masked: what the streaming reactor computes, evaluated on the whole clip.
`generate` wraps either for poses in the ReGenNet layout.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from marrs.model.blend import blend
from marrs.model.config import SamplingConfig
from marrs.model.conv import StreamState
from marrs.model.diffloss import DiffusionHead, GroupedSampler
from marrs.model.errors import InputError
from marrs.model.model import MARRS, stacked_vae
from marrs.model.weights_cache import cached
from marrs.skeleton import N_ROWS, TRANSL_ROW

Tokens = dict[str, torch.Tensor]


def _opts(model: MARRS, **kw) -> SamplingConfig:
    base = model.cfg.sampling
    return SamplingConfig(**{k: (kw[k] if kw.get(k) is not None else getattr(base, k))
                             for k in ("method", "steps", "temperature", "iterations", "blend")})


class TokenDraw:
    """Draws one token per condition row, z[u] (N, w) -> (N, d), with the sampling options
    `o`; both units' diffusion heads in lockstep (`GroupedSampler`, built once per weights
    and options), their weights as they are at construction (a stream takes one per reset,
    whole-clip sampling one per call)."""

    def __init__(self, model: MARRS, o: SamplingConfig):
        self.units, self.o = model.units, o
        self.heads = [model.generator.heads[u] for u in model.units]
        self.grouped = None
        if all(isinstance(h, DiffusionHead) for h in self.heads):
            key = ("sampler", o.method, o.steps, o.temperature)
            self.grouped = cached(model.generator, key, self.heads,
                                  lambda: GroupedSampler(self.heads, o.method, o.steps, o.temperature))

    def noise(self, generator: torch.Generator | None, n: int, device: torch.device,
              dtype: torch.dtype) -> list[torch.Tensor]:
        """The random draws of one call for n rows (none for the L2 ablation's heads)."""
        return [] if self.grouped is None else self.grouped.noise(generator, n, device, dtype)

    @property
    def n_draws(self) -> int:
        """How many tensors `noise()` gives."""
        return 0 if self.grouped is None else self.grouped.n_draws

    def __call__(self, z: Tokens, generator: torch.Generator | None,
                 noise: list[torch.Tensor] | None = None) -> Tokens:
        """`noise` (from `noise()`) replaces the draws from `generator`."""
        o = self.o
        if self.grouped is None:  # the L2 ablation: deterministic
            return {u: h.sample(z[u], method=o.method, steps=o.steps, temperature=o.temperature,
                                generator=generator) for u, h in zip(self.units, self.heads, strict=True)}
        out = self.grouped(torch.stack([z[u] for u in self.units]), generator, noise)
        return dict(zip(self.units, out.unbind(0), strict=True))


@torch.inference_mode()
def sample_causal(model: MARRS, actor: Tokens, generator: torch.Generator | None = None,
                  **overrides) -> Tokens:
    """Reactor tokens (B, L, d) for actor tokens (B, L, d), left to right."""
    o = _opts(model, **overrides)
    b, length, d = next(iter(actor.values())).shape
    reactor = {u: actor[u].new_zeros(b, length, d) for u in model.units}
    pos = torch.arange(length, device=next(iter(actor.values())).device)
    causal = model.cfg.generator.causal
    whole = model.generator.whole_clip(actor) if causal else None
    states = model.generator.actor_states(actor) if causal and whole is None else None
    draw = TokenDraw(model, o)
    for i in range(length):
        # Causal attention: positions after i cannot change position i, so leave them out.
        mask = (pos[: i + 1] >= i)[None].expand(b, -1)
        if whole is not None:
            z = whole.fuse(reactor, mask)
        else:  # the concatenate fuse; an offline model sees the actor's prefix only
            z = model.generator.fuse({u: actor[u][:, : i + 1] for u in model.units},
                                     {u: reactor[u][:, : i + 1] for u in model.units}, mask,
                                     {u: [s[:, : i + 1] for s in states[u]] for u in model.units}
                                     if states is not None else None)
        tok = draw({u: z[u][:, i] for u in model.units}, generator)
        for u in model.units:
            reactor[u][:, i] = tok[u]
    return reactor


def reveal_schedule(length: int, iterations: int) -> list[tuple[int, int]]:
    """MAR's cosine schedule over `length` tokens: per iteration, the tokens still masked
    before it and after it (at least one revealed per iteration, none left at the end)."""
    out, n_masked = [], length
    iterations = max(1, min(iterations, length))
    for k in range(iterations):
        n_next = int(math.floor(length * math.cos(math.pi / 2 * (k + 1) / iterations)))
        n_next = 0 if k == iterations - 1 else max(0, min(n_next, n_masked - 1))
        out.append((n_masked, n_next))
        n_masked = n_next
    return out


def offline_draws(model: MARRS, o: SamplingConfig, batch: int, length: int,
                  generator: torch.Generator | None, device: torch.device,
                  dtype: torch.dtype) -> list[torch.Tensor]:
    """Every random draw of `sample_offline`, in its order: the uniforms (B, L) that fix
    the reveal order, then each iteration's sampler noise."""
    draw = TokenDraw(model, o)
    out = [torch.rand(batch, length, generator=generator, device=device)]
    for n_masked, n_next in reveal_schedule(length, o.iterations):
        out += draw.noise(generator, batch * (n_masked - n_next), device, dtype)
    return out


@torch.inference_mode()
def sample_offline(model: MARRS, actor: Tokens, generator: torch.Generator | None = None,
                   draws: list[torch.Tensor] | None = None, **overrides) -> Tokens:
    """Reactor tokens (B, L, d) by MAR's iterative masked decoding in random order; the
    random draws (`offline_draws`) are taken from `generator` unless given."""
    o = _opts(model, **overrides)
    b, length, d = next(iter(actor.values())).shape
    first = next(iter(actor.values()))
    if draws is None:
        draws = offline_draws(model, o, b, length, generator, first.device, first.dtype)
    reactor = {u: actor[u].new_zeros(b, length, d) for u in model.units}
    rank = draws[0].argsort(1).argsort(1)
    whole = model.generator.whole_clip(actor)
    states = model.generator.actor_states(actor) if whole is None else None
    draw = TokenDraw(model, o)
    noise = iter(draws[1:])
    for n_masked, n_next in reveal_schedule(length, o.iterations):
        masked = rank < n_masked
        z = whole.fuse(reactor, masked) if whole is not None else model.generator.fuse(actor, reactor, masked, states)
        reveal = masked & (rank >= n_next)
        tok = draw({u: z[u][reveal] for u in model.units}, generator, [next(noise) for _ in range(draw.n_draws)])
        for u in model.units:
            reactor[u][reveal] = tok[u]
    return reactor


def check_actor(actor: np.ndarray, field: str = "actor") -> np.ndarray:
    """Validate actor poses (..., T, 56, 3); the error names the field and the frame."""
    a = np.asarray(actor)
    if a.ndim < 2 or a.shape[-2:] != (N_ROWS, 3):
        raise InputError(f"{field}: expected frames of shape ({N_ROWS}, 3) (55 axis-angle rows + "
                         f"root translation [m]), got array of shape {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        idx = np.argwhere(bad)[0]
        raise InputError(f"{field}: frame {int(idx[-3]) if a.ndim >= 3 else 0} has a non-finite "
                         f"value at row {int(idx[-2])}; every value must be finite")
    return a


@torch.inference_mode()
def generate(model: MARRS, actor: np.ndarray, mode: str = "causal", seed: int = 0,
             generator: torch.Generator | None = None, capture: bool = False, **overrides) -> np.ndarray:
    """Reactor poses (B, T, 56, 3) for actor poses (B, T, 56, 3) (or unbatched (T, 56, 3)).

    The clip is padded to whole tokens by repeating its last frame; the anchor is the
    actor's frame-0 root, as in training. `capture` (offline mode): run the sampling as one
    captured graph (`marrs.model.capture.captured_offline`), built on the first call for
    each clip shape (worth it for many clips of one shape, such as fixed windows).
    """
    if mode not in ("causal", "offline"):
        raise InputError(f"sampling mode {mode!r} is not one of: causal, offline")
    a = check_actor(actor).astype(np.float32)
    single = a.ndim == 3
    if single:
        a = a[None]
    t = a.shape[1]
    r = model.r
    pad = (-t) % r
    if pad:
        a = np.concatenate([a, np.repeat(a[:, -1:], pad, 1)], 1)
    p = next(model.parameters())
    if generator is None:
        generator = torch.Generator(device=p.device).manual_seed(seed)
    anchor = a[:, 0, TRANSL_ROW].astype(np.float64)
    o = _opts(model, **overrides)
    graph = None
    if capture and mode == "offline":
        from marrs.model.capture import captured_offline

        graph = captured_offline(model, o, a)
    if graph is not None:
        draws = offline_draws(model, o, a.shape[0], a.shape[1] // r, generator, p.device, p.dtype)
        pose = graph(a, anchor, draws)[:, :t]
    else:
        feats = sample_features(model, model.pose_features_t(torch.from_numpy(a), torch.from_numpy(anchor)),
                                mode, generator, o)
        pose = model.features_to_pose(feats, anchor)[:, :t]
    return pose[0] if single else pose


def sample_features(model: MARRS, feats: dict[str, torch.Tensor], mode: str, generator: torch.Generator | None,
                    o: SamplingConfig, draws: list[torch.Tensor] | None = None) -> dict[str, torch.Tensor]:
    """`generate`'s tensor work: the actor's normalised features (B, T, D) per data unit ->
    the reactor's decoded (and blended) ones. `draws` (offline mode): `offline_draws`."""
    # A causal VAE runs as the stream's stacked module (one chunk from an empty state is
    # the whole clip with its zero padding); a centred one as its modules.
    vae = stacked_vae(model) if model.cfg.vae.causal else None
    tokens = model.encode(feats) if vae is None else vae.encode(feats, StreamState())
    over = dataclasses.asdict(o)
    if mode == "causal":
        out = sample_causal(model, tokens, generator, **over)
    else:
        out = sample_offline(model, tokens, generator, draws, **over)
    feats = model.decode(out) if vae is None else vae.decode(out, StreamState())
    if o.blend:
        feats, _ = blend(feats, model.r)
    return feats
