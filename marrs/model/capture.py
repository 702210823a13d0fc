"""The streaming reactor's steady-state token step as one captured graph.

At streaming sizes a token costs per-op overhead (about a thousand small torch calls),
not arithmetic. After a stream's first token every step has the same shapes (the
key/value caches are fixed-size, `acf_stream.KVCache`; the conv caches always were), so
the tensor work of a step (VAE encoder chunk -> ACF step -> both diffusion heads -> VAE
decoder chunk -> blend) is traced once with `torch.jit.trace` and frozen (the weights
become constants of the graph): the graph runs without Python between the ops. What
varies between steps goes in as inputs: the actor chunk, the previous token, every cache,
the sampler's noise (drawn from the stream's generator in the order the eager step draws
it, so a seeded stream gives the same frames either way) and the step geometry's
attention biases (the caches' fill level changes the band mask for the first tokens).

The graph is built once per weights, sampling options, dtype and device (a fraction of a
second for nano), checked against the eager step on the same inputs, and warmed up before
it is handed out. Where it cannot be built or does not agree (no TorchScript in this
torch, an op the tracer refuses) the stream runs eagerly and a one-line warning says why.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

from marrs.model.config import UNITS
from marrs.model.conv import StreamState
from marrs.model.weights_cache import cached

if TYPE_CHECKING:
    from marrs.model.streaming import StreamingReactor

ATTENTIONS = ("a_attn", "r_self", "r_cross")
WARM_UP = 2  # graph runs before use


class CaptureWarning(RuntimeWarning):
    """The token step could not be captured: the stream runs eagerly."""


class _Layout:
    """How a step's state flattens into the graph's inputs and outputs."""

    def __init__(self, s: StreamingReactor):
        self.units, self.blend = s.model.units, s.opts.blend
        self.enc_keys, self.dec_keys = list(s.enc_state), list(s.dec_state)
        self.n_noise = s.draw.n_draws
        self.n_layers = len(s.cache)

    def inputs(self, s: StreamingReactor, chunk: np.ndarray, noise: list[torch.Tensor],
               biases: list[dict[str, torch.Tensor]]) -> list[torch.Tensor]:
        tail = [s.decoded_tail[u] for u in UNITS] if self.blend else []
        return [torch.from_numpy(chunk[None]), torch.from_numpy(s.anchor[None]),
                *(s.prev[u] for u in self.units), *tail, *noise,
                *(b[n] for b in biases for n in ATTENTIONS), *(s.enc_state[k] for k in self.enc_keys),
                *(s.dec_state[k] for k in self.dec_keys), *s.cache.tensors()]

    def split_inputs(self, flat: tuple[torch.Tensor, ...]) -> dict:
        it = iter(flat)
        take = lambda n: [next(it) for _ in range(n)]  # noqa: E731
        return {"chunk": next(it), "anchor": next(it),
                "prev": dict(zip(self.units, take(len(self.units)), strict=True)),
                "tail": dict(zip(UNITS, take(len(UNITS)), strict=True)) if self.blend else None,
                "noise": take(self.n_noise),
                "biases": [dict(zip(ATTENTIONS, take(3), strict=True)) for _ in range(self.n_layers)],
                "enc": take(len(self.enc_keys)), "dec": take(len(self.dec_keys)),
                "kvs": take(3 * self.n_layers)}

    def outputs(self, s: StreamingReactor, pose: torch.Tensor,
                tok: dict[str, torch.Tensor]) -> tuple[torch.Tensor, ...]:
        tail = [s.decoded_tail[u] for u in UNITS] if self.blend else []
        return (pose, *tail, *(tok[u] for u in self.units),
                *(s.enc_state[k] for k in self.enc_keys), *(s.dec_state[k] for k in self.dec_keys),
                *s.cache.tensors())

    def split_outputs(self, flat: tuple[torch.Tensor, ...]) -> dict:
        it = iter(flat)
        take = lambda n: [next(it) for _ in range(n)]  # noqa: E731
        return {"pose": next(it),
                "tail": dict(zip(UNITS, take(len(UNITS)), strict=True)) if self.blend else None,
                "tok": dict(zip(self.units, take(len(self.units)), strict=True)),
                "enc": take(len(self.enc_keys)), "dec": take(len(self.dec_keys)),
                "kvs": take(3 * self.n_layers)}


class _EagerStep(nn.Module):
    """The step as a function of the flat inputs, on a template stream whose state it
    replaces by them on every call (what is traced)."""

    def __init__(self, template: StreamingReactor, layout: _Layout):
        super().__init__()
        self.template, self.layout = template, layout
        self.geo = template.model.generator.step_plan(template.cache, template.token, True, 1,
                                                      template.device)[0]

    def forward(self, *flat: torch.Tensor) -> tuple[torch.Tensor, ...]:
        s, x = self.template, self.layout.split_inputs(flat)
        s.prev, s.decoded_tail = x["prev"], x["tail"]
        s.enc_state = StreamState(zip(self.layout.enc_keys, x["enc"], strict=True))
        s.dec_state = StreamState(zip(self.layout.dec_keys, x["dec"], strict=True))
        s.cache.load(x["kvs"], self.geo)
        feats = s.model.pose_features_t(x["chunk"], x["anchor"])
        out, tok = s._compute(feats, x["noise"], (self.geo, x["biases"]))
        return self.layout.outputs(s, s.model.features_to_pose_t(out, x["anchor"])[0], tok)


class CapturedStep:
    """A stream's steady-state token step through the frozen graph."""

    def __init__(self, graph, layout: _Layout):
        self.graph, self.layout = graph, layout

    def op_count(self) -> int:
        """The aten ops one run of the graph dispatches."""
        return sum(1 for n in self.graph.graph.nodes() if n.kind().startswith("aten::"))

    def ready(self, s: StreamingReactor) -> bool:
        """Whether the stream is in the steady state the graph was traced in (a token
        before, every cache there)."""
        return (s.prev is not None and (s.decoded_tail is not None or not self.layout.blend)
                and all(k in s.enc_state for k in self.layout.enc_keys)
                and all(k in s.dec_state for k in self.layout.dec_keys)
                and all(t is not None for t in s.cache.tensors()))

    def __call__(self, s: StreamingReactor, chunk: np.ndarray) -> tuple[np.ndarray, dict[str, torch.Tensor]]:
        """As `StreamingReactor._decoded` of the actor chunk (r, 56, 3) float32 (the same
        draws from the stream's generator): the reactor token's poses and the token."""
        plan = s.model.generator.step_plan(s.cache, s.token, True, 1, s.device)
        noise = s.draw.noise(s.generator, 1, s.device, s.dtype)
        with torch.jit.optimized_execution(False):  # the frozen graph as it is: no profiling runs
            y = self.layout.split_outputs(self.graph(*self.layout.inputs(s, chunk, noise, plan[1])))
        s.decoded_tail = y["tail"]
        s.enc_state.update(zip(self.layout.enc_keys, y["enc"], strict=True))
        s.dec_state.update(zip(self.layout.dec_keys, y["dec"], strict=True))
        s.cache.load(y["kvs"], plan[0])
        return y["pose"].numpy(), y["tok"]


def _trace(step: nn.Module, example: list[torch.Tensor], params: list[nn.Parameter]):
    """`step` traced on `example`, frozen, checked against `step` itself and warmed up;
    or why not (a string). `params`: the model's, kept out of autograd while tracing
    (modules run as they are, e.g. one-way AUM or the L2 head, bring their parameters
    in as constants, which the tracer takes only without requires_grad)."""
    if not hasattr(torch, "jit") or not hasattr(torch.jit, "trace") or not hasattr(torch.jit, "freeze"):
        return f"torch {torch.__version__} has no torch.jit.trace/freeze"
    grads = [(p, p.requires_grad) for p in params]
    try:
        for p, _ in grads:
            p.requires_grad_(False)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the tracer's notes and the API's deprecation
            graph = torch.jit.freeze(torch.jit.trace(step, tuple(example), check_trace=False).eval())
        want = step(*example)
        with torch.jit.optimized_execution(False):
            for _ in range(WARM_UP):
                got = graph(*example)
    except Exception as e:  # noqa: BLE001 -- any failure to capture means: run eagerly
        return f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
    finally:
        for p, g in grads:
            p.requires_grad_(g)
    tol = 1e-4 if params[0].dtype == torch.float32 else 1e-9
    for w, g in zip(want, got, strict=True):
        if w.shape != g.shape or not torch.allclose(w, g, rtol=0, atol=tol):
            return f"the captured graph differs from the eager code (max {float((w - g).abs().max()):.3g})"
    return graph


def _build(s: StreamingReactor) -> CapturedStep | str:
    """The captured step for streams like `s`, or why there is none."""
    from marrs.model.streaming import StreamingReactor
    from marrs.skeleton import N_ROWS, TRANSL_ROW

    tmpl = StreamingReactor(s.model, seed=s.seed, reanchor_distance=None, capture=False,
                            **dataclasses.asdict(s.opts))
    rest = np.zeros((2 * tmpl.r, N_ROWS, 3), np.float32)
    rest[:, TRANSL_ROW, 1] = 0.9
    rest[tmpl.r:, :TRANSL_ROW] = 0.1  # a second token unlike the first
    tmpl.push(rest)  # two tokens: the template is now at a steady step
    layout = _Layout(tmpl)
    plan = tmpl.model.generator.step_plan(tmpl.cache, tmpl.token, True, 1, tmpl.device)
    noise = tmpl.draw.noise(tmpl.generator, 1, tmpl.device, tmpl.dtype)
    example = [t.clone() for t in layout.inputs(tmpl, rest[tmpl.r:], noise, plan[1])]
    graph = _trace(_EagerStep(tmpl, layout), example, list(s.model.parameters()))
    return graph if isinstance(graph, str) else CapturedStep(graph, layout)


def captured_step(s: StreamingReactor) -> CapturedStep | None:
    """The captured steady-state step for the stream `s` (None, with a warning, where it
    cannot be built: the stream then runs eagerly)."""
    if s.model.cfg.generator.fuse != "acf":
        return None  # streaming refuses the concatenate fuse anyway
    o = s.opts
    key = ("captured", o.method, o.steps, o.temperature, o.blend, s.dtype, str(s.device))
    with torch.inference_mode():
        hit = cached(s.model, key, [s.model], lambda: _build(s))
    if isinstance(hit, str):
        warnings.warn(f"token step not captured ({hit}); streaming runs eagerly", CaptureWarning, stacklevel=3)
        return None
    return hit


class _OfflineCore(nn.Module):
    """Offline `generate` after its input checks as a function of tensors: the actor's
    poses (B, T, 56, 3) float32, the anchors (B, 3) float64, then the draws
    (`sampling.offline_draws`) -> the reactor's poses (B, T, 56, 3)."""

    def __init__(self, model, o):
        super().__init__()
        self.m, self.o = [model], o  # in a list: not a submodule (its weights are constants)

    def forward(self, pose: torch.Tensor, anchor: torch.Tensor, *draws: torch.Tensor) -> torch.Tensor:
        from marrs.model.sampling import sample_features

        m = self.m[0]
        out = sample_features(m, m.pose_features_t(pose, anchor), "offline", None, self.o, list(draws))
        return m.features_to_pose_t(out, anchor)


class CapturedOffline:
    """Offline sampling of clips of one shape through a frozen graph."""

    def __init__(self, graph):
        self.graph = graph

    def __call__(self, pose: np.ndarray, anchor: np.ndarray, draws: list[torch.Tensor]) -> np.ndarray:
        """Actor poses (B, T, 56, 3) float32 and anchors (B, 3) -> reactor poses."""
        with torch.jit.optimized_execution(False):
            return self.graph(torch.from_numpy(pose), torch.from_numpy(anchor), *draws).numpy()


MAX_OFFLINE_SHAPES = 8  # graphs kept per model and options (one per clip shape)


def captured_offline(model, o, pose: np.ndarray) -> CapturedOffline | None:
    """The captured offline sampler for actor clips shaped like `pose` (B, T, 56, 3), T a
    multiple of r, with options `o`, built on first use; None, with a warning, where it
    cannot be built."""
    from marrs.model.sampling import offline_draws

    p = next(model.parameters())
    graphs = cached(model, ("captured_offline", o, p.dtype, str(p.device)), [model], dict)
    shape = tuple(pose.shape[:2])
    hit = graphs.get(shape)
    if hit is None:
        if len(graphs) >= MAX_OFFLINE_SHAPES:
            graphs.clear()
        g = torch.Generator(device=p.device).manual_seed(0)
        example = torch.from_numpy(np.ascontiguousarray(pose, np.float32)).clone()
        example = [example, example[:, 0, -1].double(),
                   *offline_draws(model, o, shape[0], shape[1] // model.r, g, p.device, p.dtype)]
        with torch.inference_mode():
            graph = _trace(_OfflineCore(model, o), example, list(model.parameters()))
        hit = graphs[shape] = graph if isinstance(graph, str) else CapturedOffline(graph)
    if isinstance(hit, str):
        warnings.warn(f"offline sampling not captured ({hit}); it runs eagerly", CaptureWarning, stacklevel=3)
        return None
    return hit
