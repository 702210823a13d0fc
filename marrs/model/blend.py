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
        prev = None if last is None else last[u]
        seq = x if prev is None else torch.cat([prev, x], 1)
        first = torch.arange(0, t, r, device=x.device) + (0 if prev is None else prev.shape[1])
        jump = x.new_zeros(b, t // r, d)
        ok = first >= 2  # a token with two frames before it
        f = first[ok]
        jump[:, ok] = seq[:, f] - 2 * seq[:, f - 1] + seq[:, f - 2]
        w = 1.0 - torch.arange(1, r + 1, device=x.device, dtype=x.dtype) / r  # (r,)
        out[u] = x - (jump[:, :, None, :] * w[None, None, :, None]).reshape(b, t, d)
        tail[u] = seq[:, -2:]
    return out, tail
