"""Batched rotations that align directions (numpy, any leading shape, fast on small
batches: the camera fit calls them a few times per frame, so each is written in as few
numpy calls as its maths allows; numpy's cost per call, not per element, is what counts)."""

from __future__ import annotations

import numpy as np

from marrs.rotations import matrix_to_axis_angle

_I3 = np.eye(3)
sum_over = _sum = np.add.reduce  # x.sum(axis) without its Python wrapper
# Index arrays for `take` (fancy indexing with a list costs several times more on small arrays)
_P1, _P2 = np.array([1, 2, 0]), np.array([2, 0, 1])  # (a x b)_i = a_{i+1} b_{i+2} - a_{i+2} b_{i+1}
_SKEW_A, _SKEW_B, _DIAG = np.array([7, 2, 3]), np.array([5, 6, 1]), np.array([0, 4, 8])  # of a flattened 3 x 3
_COS_FAR = -0.866  # cos(150 degrees)


def cross(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
    """a x b over `axis` (several times faster than np.cross on small arrays)."""
    return a.take(_P1, axis) * b.take(_P2, axis) - a.take(_P2, axis) * b.take(_P1, axis)


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.sqrt(_sum(v * v, -1, keepdims=True)), 1e-12)


def smallest_rotations(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) of least angle taking directions a onto b (..., 3) (any
    lengths); half a turn about an axis perpendicular to a where they are opposite.

    With K = b a^T - a b^T (the cross-product matrix of a x b), n = |a| |b| and
    d = a . b: R = I + K / n + K^2 / (n (n + d)), Rodrigues' formula for unit vectors
    scaled through."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    n = np.maximum(np.sqrt(_sum(a * a, -1) * _sum(b * b, -1)), 1e-24)
    d = _sum(a * b, -1)
    ab = a[..., :, None] * b[..., None, :]
    k = ab.swapaxes(-1, -2) - ab
    n1 = n[..., None, None]
    r = _I3 + k / n1 + (k @ k) / (n1 * np.maximum(n1 + d[..., None, None], 1e-12 * n1))
    opposite = d < (-1.0 + 1e-9) * n
    if np.count_nonzero(opposite):
        ua = unit(a)
        helper = np.where(np.abs(ua[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
        axis = unit(cross(ua, helper))
        half_turn = 2.0 * axis[..., :, None] * axis[..., None, :] - _I3
        r = np.where(opposite[..., None, None], half_turn, r)
    return r


def frames(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Orthonormal frames (..., 3, 3), columns: first, second made perpendicular to it,
    their cross product."""
    e1 = unit(first)
    e2 = unit(second - _sum(second * e1, -1, keepdims=True) * e1)
    out = np.empty(e1.shape + (3,))
    out[..., 0], out[..., 1], out[..., 2] = e1, e2, cross(e1, e2)
    return out


def triad(src1: np.ndarray, src2: np.ndarray, dst1: np.ndarray, dst2: np.ndarray) -> np.ndarray:
    """Rotation (..., 3, 3) taking src1 onto dst1 exactly and src2 as near dst2 as that
    allows (the TRIAD method)."""
    return frames(dst1, dst2) @ np.swapaxes(frames(src1, src2), -1, -2)


def axis_angles(m: np.ndarray) -> np.ndarray:
    """Axis-angle vectors (..., 3) of rotation matrices (..., 3, 3) (orthonormal: the
    fit's products of rotations), in a few numpy calls: the angle from the trace and the
    skew part (atan2, exact near 0); past 150 degrees, where the skew part fades, through
    quaternions (marrs.rotations.matrix_to_axis_angle)."""
    flat = m.reshape(m.shape[:-2] + (9,))
    v = flat.take(_SKEW_A, -1) - flat.take(_SKEW_B, -1)  # 2 sin(angle) axis
    trace = _sum(flat.take(_DIAG, -1), -1)
    s2 = np.sqrt(_sum(v * v, -1))
    small = s2 < 1e-12
    factor = np.where(small, 0.5, np.arctan2(s2, trace - 1.0) / np.where(small, 1.0, s2))
    out = v * factor[..., None]
    far = trace < 1.0 + 2.0 * _COS_FAR
    if np.count_nonzero(far):
        out[far] = matrix_to_axis_angle(m[far])
    return out


def solve3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x (..., 3) with a x = b for 3 x 3 systems a (..., 3, 3) (Cramer's rule: a's
    inverse is its columns' cross products over its determinant; a few numpy calls
    where np.linalg.solve's own cost would dominate on small batches)."""
    k = cross(a.take(_P1, -1), a.take(_P2, -1), axis=-2)  # columns: c1 x c2, c2 x c0, c0 x c1
    det = _sum(a[..., :, 0] * k[..., :, 0], -1)
    return _sum(b[..., :, None] * k, -2) / det[..., None]
