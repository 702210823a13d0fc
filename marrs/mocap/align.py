"""Batched rotations that align directions (numpy, any leading shape, fast on small
batches: the camera fit calls them a few times per frame)."""

from __future__ import annotations

import numpy as np

_I3 = np.eye(3)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (several times faster than np.cross on small arrays)."""
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def unit(v: np.ndarray) -> np.ndarray:
    n = np.sqrt((v * v).sum(-1, keepdims=True))
    return v / np.maximum(n, 1e-12)


def smallest_rotations(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) of least angle taking directions a onto b (..., 3); half a
    turn about an axis perpendicular to a where they are opposite."""
    a, b = unit(np.asarray(a, dtype=np.float64)), unit(np.asarray(b, dtype=np.float64))
    v = cross(a, b)
    c = (a * b).sum(-1)
    opposite = c < -1.0 + 1e-9
    if np.any(opposite):
        helper = np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
        axis = unit(cross(a, helper))
        half_turn = 2.0 * axis[..., :, None] * axis[..., None, :] - _I3
    k = np.zeros(v.shape + (3,))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    k[..., 1, 0], k[..., 2, 0], k[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    r = _I3 + k + (k @ k) / np.maximum(1.0 + c, 1e-12)[..., None, None]
    return np.where(opposite[..., None, None], half_turn, r) if np.any(opposite) else r


def frames(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Orthonormal frames (..., 3, 3), columns: first, second made perpendicular to it,
    their cross product."""
    e1 = unit(first)
    e2 = unit(second - (second * e1).sum(-1, keepdims=True) * e1)
    return np.stack([e1, e2, cross(e1, e2)], -1)


def triad(src1: np.ndarray, src2: np.ndarray, dst1: np.ndarray, dst2: np.ndarray) -> np.ndarray:
    """Rotation (..., 3, 3) taking src1 onto dst1 exactly and src2 as near dst2 as that
    allows (the TRIAD method)."""
    return frames(dst1, dst2) @ np.swapaxes(frames(src1, src2), -1, -2)
