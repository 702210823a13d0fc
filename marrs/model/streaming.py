"""The streaming reactor: push actor frames as they arrive, get reactor frames back.

Every r = 4 actor frames make one token; for it the reactor's next r frames come out, so
a frame leaves at most r - 1 frames after the actor frame it answers (plus compute):
r / fps = 133 ms per token at 30 fps. Nothing waits on later frames. An anticipating model
(`generator.condition = "past"`) conditions reactor token t on actor tokens < t: its
token 0 comes out with the first actor frame and token t + 1 with the actor's token t, so
every reactor frame is out by the time the actor frame of the same index arrives
(`lag_frames` = 0).

State is bounded: per-conv caches of the causal VAE (`StreamState`), per-layer key/value
caches of the last `context_tokens` tokens, and a raw-frame history long enough to rebuild
both. Without re-anchoring the output equals `sample_causal` over the whole clip with the
same seed (a test holds it to that).

Re-anchoring: features carry translation relative to an anchor (in training the actor's
root at the window's first frame). When the actor wanders more than `reanchor_distance`
[m] (horizontally) from the anchor, the anchor moves to the actor's root at the start of
the current context window and every cache is rebuilt from the raw
history in the new frame; the emitted reactor frames are in world coordinates, so the
reactor's root stays continuous.

Where the reactor stands: a clip starts with the two placed for its interaction, and the
model's first tokens put its reactor where training had it. A robot is already standing
somewhere when a person walks up. `reactor_start` (a pose (56, 3) in the actor's
coordinates: the robot's own place, heading and posture) primes the stream with
`PRIME_TOKENS` tokens of both standing still, the actor in its first frame and the reactor
in that pose, as if they had stood so before the stream began; the caches are built from
that past as a re-anchoring builds them, and the first reactor frame continues from it.
"""

from __future__ import annotations

import numpy as np
import torch

from marrs.model.blend import blend
from marrs.model.capture import captured_step
from marrs.model.conv import StreamState
from marrs.model.errors import InputError
from marrs.model.model import MARRS, stacked_vae
from marrs.model.sampling import TokenDraw, _opts, check_actor
from marrs.model.vae import decoder_history_tokens, encoder_history_frames
from marrs.skeleton import N_ROWS, TRANSL_ROW

HORIZONTAL = [0, 2]  # x and z; y is up
FADE_S = 1.0  # [s] over which a re-anchoring's root gap is faded out
PRIME_TOKENS = 8  # tokens of standing still before the stream when `reactor_start` is given


class StreamingReactor:
    def __init__(self, model: MARRS, seed: int = 0, reanchor_distance: float | None = 1.5,
                 capture: bool = True, reactor_start: np.ndarray | None = None, **overrides):
        if not model.cfg.generator.causal:
            raise ValueError(f"model {model.cfg.name!r} is offline (non-causal); streaming "
                             "needs a causal model")
        if reactor_start is not None:
            reactor_start = check_actor(reactor_start, "reactor_start").astype(np.float32)
            if reactor_start.shape != (N_ROWS, 3):
                raise InputError(f"reactor_start: one pose ({N_ROWS}, 3), got {reactor_start.shape}")
            if model.generator.lead:
                raise InputError(f"model {model.cfg.name!r} anticipates (condition 'past'); "
                                 "reactor_start primes models conditioned on the present only")
        self.reactor_start = reactor_start
        self.model = model.eval()
        self.opts = _opts(model, **overrides)
        self.seed = seed
        self.reanchor_distance = reanchor_distance
        self.r = model.r
        self.lead = model.generator.lead  # reactor tokens ahead of the actor's (0 or 1)
        self.window = model.cfg.generator.context_tokens
        vcfg = model.cfg.vae
        hist_tokens = self.window + 1 + decoder_history_tokens(vcfg)
        self.history_frames = self.r * hist_tokens + encoder_history_frames(vcfg)
        self.history_frames += (-self.history_frames) % self.r
        p = next(model.parameters())
        self.device, self.dtype = p.device, p.dtype
        self.capture = capture
        self.reset()

    def reset(self) -> None:
        self.generator = torch.Generator(device=self.device).manual_seed(self.seed)
        self.pending: list[np.ndarray] = []
        self.actor_hist = np.zeros((0, N_ROWS, 3), np.float32)
        self.reactor_hist = np.zeros((0, N_ROWS, 3), np.float32)
        self.enc_state, self.dec_state = StreamState(), StreamState()
        self.vae = stacked_vae(self.model)
        self.cache = self.model.generator.new_cache()
        self.draw = TokenDraw(self.model, self.opts)
        self.prev: dict[str, torch.Tensor] | None = None
        self.decoded_tail: dict[str, torch.Tensor] | None = None  # the token blend's state
        self.token = 0  # index of the next reactor token
        self.frames_in = 0
        self.frames_out = 0
        self.anchor: np.ndarray | None = None
        self.reanchors = 0
        self.root_offset = np.zeros(3)  # [m] root gap at the last re-anchoring, being faded out
        self.fade_done = 0  # frames emitted since then
        # The steady-state token step as one captured graph (`marrs.model.capture`), built
        # once per weights, options and dtype; None: every step runs eagerly.
        self.captured = captured_step(self) if self.capture else None

    # -- public ----------------------------------------------------------------------------
    @property
    def lag_frames(self) -> int:
        """Actor frames that must arrive after actor frame k before reactor frame k is out:
        r - 1 when the reactor's token is conditioned on the actor's token of the same
        time, 0 with anticipation."""
        return max(0, self.r - 1 - self.lead * self.r)

    @torch.inference_mode()
    def push(self, frames: np.ndarray) -> np.ndarray:
        """Actor frames (n, 56, 3) or one frame (56, 3) -> the reactor frames completed by
        them, (m, 56, 3) float32 with m a multiple of r (often 0); the last of them is
        reactor frame `frames_out - 1`."""
        f = np.asarray(frames)
        if f.ndim == 2:
            f = f[None]
        try:
            check_actor(f, "actor frames")
        except ValueError as e:  # re-raise with the stream's frame number
            bad = np.argwhere(~np.isfinite(f)) if f.ndim == 3 else []
            if len(bad):
                e.args = (f"actor frames: stream frame {self.frames_in + int(bad[0][0])} has a "
                          f"non-finite value at row {int(bad[0][1])}; every value must be finite",)
            raise
        out = []
        for frame in f.astype(np.float32):
            if self.anchor is None:  # a stream's first frame
                self.anchor = frame[TRANSL_ROW].astype(np.float64)
                if self.reactor_start is not None:
                    self._prime(frame)
                if self.lead:  # token 0 needs no actor token: out at once
                    out.append(self._emit(*self._decoded(None)))
            self.pending.append(frame)
            self.frames_in += 1
            if len(self.pending) == self.r:
                out.append(self._token_step(np.stack(self.pending)))
                self.pending = []
        return np.concatenate(out) if out else np.zeros((0, N_ROWS, 3), np.float32)

    def state_nbytes(self) -> int:
        kv = sum(c.nbytes() for layer in self.cache for c in layer.values())
        return (kv + self.enc_state.nbytes() + self.dec_state.nbytes()
                + self.actor_hist.nbytes + self.reactor_hist.nbytes)

    # -- internals -------------------------------------------------------------------------
    def _feats(self, pose: np.ndarray) -> dict[str, torch.Tensor]:
        return self.model.pose_features_t(torch.from_numpy(pose[None]), torch.from_numpy(self.anchor[None]))

    def _token_step(self, chunk: np.ndarray) -> np.ndarray:
        if self.token > self.lead and self._drifted(chunk):
            self._reanchor()
        self.actor_hist = np.concatenate([self.actor_hist, chunk])[-self.history_frames:]
        if self.captured is not None and self.captured.ready(self):
            return self._emit(*self.captured(self, chunk))
        return self._emit(*self._decoded(self._feats(chunk)))

    def _decoded(self, feats: dict[str, torch.Tensor] | None) -> tuple[np.ndarray, dict[str, torch.Tensor]]:
        """The eager step: `_compute`, then the poses (r, 56, 3) of its features."""
        out, tok = self._compute(feats)
        return self.model.features_to_pose(out, self.anchor[None])[0], tok

    def _compute(self, feats: dict[str, torch.Tensor] | None, noise: list[torch.Tensor] | None = None,
                 plan=None) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
        """The tensor work of one token: the actor chunk's features (1, r, D) per data unit
        (None for an anticipating model's token 0) -> (the next reactor token's decoded,
        blended features (1, r, D) per data unit, the token (1, d) per model unit); the
        VAE, key/value and blend state advance. `noise` and `plan` replace the sampler's
        draws and the step's geometry (the captured step passes them in)."""
        m = self.model
        actor = None if feats is None else {u: t[:, -1] for u, t in self.vae.encode(feats, self.enc_state).items()}
        z = m.generator.step(self.cache, actor, self.token, self.prev, plan=plan)
        tok = self.draw(z, self.generator, noise)  # (1, d) per unit
        out = self.vae.decode({u: tok[u][:, None] for u in m.units}, self.dec_state)
        if self.opts.blend:
            out, self.decoded_tail = blend(out, self.r, self.decoded_tail)
        return out, tok

    def _emit(self, pose: np.ndarray, tok: dict[str, torch.Tensor]) -> np.ndarray:
        """Emit the poses (r, 56, 3) of the reactor token `tok`."""
        if self.root_offset.any():
            pose = self._continue_root(pose)
        self.reactor_hist = np.concatenate([self.reactor_hist, pose])[-self.history_frames:]
        self.prev = tok
        self.token += 1
        self.frames_out += self.r
        return pose

    def _continue_root(self, pose: np.ndarray) -> np.ndarray:
        """Add the re-anchoring gap to the root, faded out linearly over FADE_S."""
        fade = max(1, round(self.model.cfg.fps * FADE_S))
        k = self.fade_done + np.arange(1, len(pose) + 1)  # frames since re-anchoring
        pose = pose.copy()
        pose[:, TRANSL_ROW] += np.clip(1.0 - k / fade, 0.0, 1.0)[:, None] * self.root_offset
        self.fade_done += len(pose)
        if self.fade_done >= fade:
            self.root_offset = np.zeros(3)
        return pose

    def _drifted(self, chunk: np.ndarray) -> bool:
        if self.reanchor_distance is None:
            return False
        # The actor alone: the anchor is its root, as in training. The reactor stands about
        # a metre from the actor, and re-anchoring to the actor cannot bring it closer, so
        # judging it too re-anchored (and rebuilt every cache) on nearly every token.
        d = np.linalg.norm(chunk[-1, TRANSL_ROW, HORIZONTAL] - self.anchor[HORIZONTAL])
        return bool(d > self.reanchor_distance)

    def _prime(self, frame: np.ndarray) -> None:
        """A past of PRIME_TOKENS tokens: the actor still in `frame`, the reactor still in
        `reactor_start`; every cache is built from it and the stream continues at token
        PRIME_TOKENS."""
        n = PRIME_TOKENS * self.r
        self.actor_hist = np.repeat(frame[None], n, 0)
        self.reactor_hist = np.repeat(self.reactor_start[None], n, 0)
        self.token = PRIME_TOKENS
        self._rebuild()

    def _reanchor(self) -> None:
        """Move the anchor to the actor's root at the start of the context window and
        rebuild every cache from the raw histories."""
        n_a = self.actor_hist.shape[0] // self.r
        self.anchor = self.actor_hist[max(0, n_a - self.window) * self.r, TRANSL_ROW].astype(np.float64)
        self._rebuild()
        self.reanchors += 1

    def _rebuild(self) -> None:
        """Every cache from the raw histories in the present anchor's frame (an
        anticipating model's reactor history ends one token later than the actor's)."""
        m, w, r = self.model, self.window, self.r
        n_a, n_r = self.actor_hist.shape[0] // r, self.reactor_hist.shape[0] // r
        a0, r0 = self.token - self.lead - n_a, self.token - n_r  # the histories' first tokens
        self.enc_state, self.dec_state = StreamState(), StreamState()
        actor = self.vae.encode(self._feats(self.actor_hist), self.enc_state)  # (1, n_a, d)
        reactor = m.encode(self._feats(self.reactor_hist))
        # Fill the decoder caches (the frames are out already). The re-encoded history
        # decodes close to, not exactly onto, what was emitted: the gap at the last frame
        # is carried forward and faded out so the reactor's root stays continuous.
        decoded = self.vae.decode(reactor, self.dec_state)
        self.decoded_tail = {u: f[:, -2:] for u, f in decoded.items()}  # in the new frame
        seen = m.features_to_pose(decoded, self.anchor[None])[0]
        self.root_offset = (self.reactor_hist[-1, TRANSL_ROW] - seen[-1, TRANSL_ROW]).astype(np.float64)
        self.fade_done = 0
        self.cache = m.generator.new_cache()
        # Replay the last w reactor positions whose conditioning actor token is at hand.
        j0 = max(r0, self.token - w, a0 + self.lead if a0 > 0 else 0)
        for j in range(j0, self.token):
            a = j - self.lead - a0
            cond = None if j - self.lead < 0 else {u: actor[u][:, a] for u in m.units}
            prev = None if j == j0 else {u: reactor[u][:, j - 1 - r0] for u in m.units}
            m.generator.step(self.cache, cond, j, prev)
        self.prev = {u: reactor[u][:, n_r - 1] for u in m.units}


def stream_clip(reactor: StreamingReactor, actor: np.ndarray, chunk: int = 240, progress=None) -> np.ndarray:
    """The reactor's frames for a whole clip (T, 56, 3), pushed `chunk` frames at a time (a
    long clip shows progress and holds one chunk of inputs at once; the frames are those of
    one push, streaming being exact across calls); the last token is finished by repeating
    the last frame. `progress(n)` is called with each chunk's frame count."""
    out = []
    for start in range(0, len(actor), chunk):
        part = actor[start : start + chunk]
        out.append(reactor.push(part))
        if progress is not None:
            progress(len(part))
    pad = (-len(actor)) % reactor.model.r
    if pad:
        out.append(reactor.push(np.repeat(actor[-1:], pad, 0)))
    return np.concatenate(out)[: len(actor)]
