"""Fixed-length windows as ReGenNet makes them: longer clips get a random consecutive
crop, shorter ones are padded by repeating the last frame."""

from __future__ import annotations

import numpy as np

# ReGenNet's window per dataset style [frames at 30 fps].
WINDOW = {"ntu": 60, "chi3d": 150}


def crop_or_pad(x: np.ndarray, length: int, rng: np.random.Generator | None = None,
                start: int | None = None) -> np.ndarray:
    """Window `length` frames of `x` (T, ...) along axis 0.

    Crops at `start` if given, else at a random start drawn from `rng` (required then).
    Pads with copies of the last frame.
    """
    if length < 1:
        raise ValueError(f"window length must be >= 1, got {length}")
    t = x.shape[0]
    if t >= length:
        if start is None:
            if rng is None:
                raise ValueError("crop_or_pad needs rng or start to crop a longer clip")
            start = int(rng.integers(0, t - length + 1))
        if not 0 <= start <= t - length:
            raise ValueError(f"crop start {start} out of range 0..{t - length}")
        return x[start:start + length]
    pad = np.repeat(x[-1:], length - t, axis=0)
    return np.concatenate([x, pad], axis=0)
