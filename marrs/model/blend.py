"""Token-boundary blend: spread the jump at each generated token's first frame over the
token's frames.

The UD-VAE reproduces a token's own frames to millimetres, but consecutive *generated*
tokens do not always meet: measured on the shipped nano (20 streamed test clips, the
decoder as trained), the wrists moved a median 32.1 mm from a token's last frame to the
next token's first, against 3.9 mm between frames inside a token, and 1.1 mm for the real
reactors everywhere: a staircase at 7.5 Hz. The blend takes the jump (the first frame
minus the straight continuation of the two frames before it) and removes
1 - (k + 1) / r of it from frame k of the token (k = 0 .. r-1), so the jump becomes r equal
steps and the token's last frame stays as decoded. It is causal, works on normalised
features (rotations in 6D, translation in metres), and keeps only the last two decoded
frames between tokens, so streaming and whole-clip sampling give the same frames.
"""

from __future__ import annotations

import torch

Feats = dict[str, torch.Tensor]  # unit -> (B, T, D)


def blend(feats: Feats, r: int, last: Feats | None = None) -> tuple[Feats, Feats]:
    """Decoded features (B, T, D) per unit, T a multiple of r, following `last` (the two
    decoded frames before them, or None at a stream's start) -> (blended features, the
    two last decoded frames to pass on)."""
    out, tail = {}, {}
    for u, x in feats.items():
        b, t, d = x.shape
        n = t // r
        w = 1.0 - torch.arange(1, r + 1, device=x.device, dtype=x.dtype) / r  # (r,)
        p = 0 if last is None else last[u].shape[1]
        seq = x if p == 0 else torch.cat([last[u], x], 1)  # token j's first frame: seq[:, p + r j]
        if p >= 2:
            jump = _jump(seq, p, r, n)
        else:  # token 0 has not two frames before it: no jump (r >= 2: every later one has)
            jump = torch.cat([x.new_zeros(b, min(1, n), d), _jump(seq, p + r, r, max(n - 1, 0))], 1)
        out[u] = x - (jump[:, :, None, :] * w[None, None, :, None]).reshape(b, t, d)
        tail[u] = seq[:, -2:]
    return out, tail


def _jump(seq: torch.Tensor, first: int, r: int, n: int) -> torch.Tensor:
    """For the n tokens whose first frames are seq[:, first + r j]: that frame minus the
    straight continuation of the two frames before it, (B, n, D)."""
    at = lambda k: seq[:, k::r][:, :n]  # noqa: E731
    return at(first) - 2 * at(first - 1) + at(first - 2)
