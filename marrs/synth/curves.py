"""Smooth time curves: minimum-jerk transitions, keyframe tracks and low-frequency sway.

Every curve is C2 (continuous acceleration), so velocity, acceleration and jerk of
the generated motion stay bounded.
"""

from __future__ import annotations

import numpy as np

FPS = 30.0


def smoothstep(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk blend 0 -> 1 on u in [0, 1] (clipped outside)."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def ramp(t: np.ndarray, start: float, duration: float) -> np.ndarray:
    """0 before `start` [s], 1 after `start + duration`, minimum-jerk between."""
    return smoothstep((t - start) / max(duration, 1e-3))


def pulse(t: np.ndarray, start: float, rise: float, hold: float, fall: float) -> np.ndarray:
    """0 -> 1 over `rise`, hold, back to 0 over `fall` [s]."""
    return ramp(t, start, rise) * (1.0 - ramp(t, start + rise + hold, fall))


def track(t: np.ndarray, keys: list[tuple[float, np.ndarray | float]]) -> np.ndarray:
    """Piecewise minimum-jerk interpolation through keyframes [(time [s], value), ...].

    Values may be scalars or arrays of one shape; before the first key the first value
    holds, after the last the last.
    """
    keys = sorted(keys, key=lambda k: k[0])
    v0 = np.asarray(keys[0][1], dtype=np.float64)
    out = np.broadcast_to(v0, t.shape + v0.shape).copy()
    for (ta, va), (tb, vb) in zip(keys[:-1], keys[1:], strict=True):
        w = ramp(t, ta, tb - ta)
        w = w.reshape(w.shape + (1,) * v0.ndim)
        out = out + w * (np.asarray(vb, dtype=np.float64) - np.asarray(va, dtype=np.float64))
    return out


def sway(t: np.ndarray, rng: np.random.Generator, amplitude: float, dims: int = 1,
         freq: tuple[float, float] = (0.15, 0.6)) -> np.ndarray:
    """Idle motion: a sum of three slow sines per dimension, (T, dims)."""
    out = np.zeros(t.shape + (dims,))
    for _ in range(3):
        f = rng.uniform(*freq, size=dims)
        ph = rng.uniform(0, 2 * np.pi, size=dims)
        out += np.sin(2 * np.pi * f * t[:, None] + ph) * rng.uniform(0.3, 1.0, size=dims)
    return amplitude * out / 3.0


def times(frames: int) -> np.ndarray:
    return np.arange(frames) / FPS
