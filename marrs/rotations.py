"""Rotation conversions, vectorised over any leading shape, safe near 0 and pi.

Conventions: axis-angle `(..., 3)` (direction = axis, norm = angle [rad]); matrices
`(..., 3, 3)` acting on column vectors; quaternions `(..., 4)` as (w, x, y, z) with
w >= 0; 6D `(..., 6)` = the first two ROWS of the matrix, flattened (PyTorch3D's and
ReGenNet's convention). numpy only; `marrs.rotations_torch` has the torch twins.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-8


def axis_angle_to_matrix(aa: np.ndarray) -> np.ndarray:
    """Rodrigues' formula; Taylor series for small angles."""
    aa = np.asarray(aa, dtype=np.float64)
    theta2 = np.sum(aa * aa, axis=-1)[..., None, None]
    theta = np.sqrt(theta2)
    small = theta2 < 1e-12
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)  # sin(t)/t
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))  # (1-cos)/t^2
    k = skew(aa)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + a * k + b * (k @ k)


def skew(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix [v]_x (..., 3, 3) of vectors (..., 3)."""
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def matrix_to_quaternion(m: np.ndarray) -> np.ndarray:
    """Shepperd's method: picks the best-conditioned of four formulas per element."""
    m = np.asarray(m, dtype=np.float64)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # Candidate 4*q_i^2 for i = w, x, y, z.
    cand = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22,
                     1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = np.argmax(cand, axis=-1)
    r = np.sqrt(np.maximum(np.take_along_axis(cand, best[..., None], -1)[..., 0], _EPS))
    s = 0.5 / r
    d21, d02, d10 = m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]
    s21, s02, s10 = m[..., 2, 1] + m[..., 1, 2], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 0] + m[..., 0, 1]
    q = np.stack([
        np.stack([0.5 * r, d21 * s, d02 * s, d10 * s], -1),
        np.stack([d21 * s, 0.5 * r, s10 * s, s02 * s], -1),
        np.stack([d02 * s, s10 * s, 0.5 * r, s21 * s], -1),
        np.stack([d10 * s, s02 * s, s21 * s, 0.5 * r], -1),
    ], -2)
    q = np.take_along_axis(q, best[..., None, None], -2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    q = q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), _EPS)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def quaternion_to_axis_angle(q: np.ndarray) -> np.ndarray:
    """atan2-based, exact near 0 and pi; returns angles in [0, pi]."""
    q = np.asarray(q, dtype=np.float64)
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    small = s < 1e-8
    # angle / sin(angle/2) -> 2 / w as the angle -> 0
    factor = np.where(small, 2.0 / np.maximum(q[..., :1], _EPS), angle / np.where(small, 1.0, s))
    return v * factor


def axis_angle_to_quaternion(aa: np.ndarray) -> np.ndarray:
    aa = np.asarray(aa, dtype=np.float64)
    theta = np.linalg.norm(aa, axis=-1, keepdims=True)
    half = 0.5 * theta
    small = theta < 1e-6
    k = np.where(small, 0.5 - theta * theta / 48.0, np.sin(half) / np.where(small, 1.0, theta))
    q = np.concatenate([np.cos(half), aa * k], -1)
    return np.where(q[..., :1] < 0, -q, q)


def matrix_to_axis_angle(m: np.ndarray) -> np.ndarray:
    return quaternion_to_axis_angle(matrix_to_quaternion(m))


def matrix_to_6d(m: np.ndarray) -> np.ndarray:
    m = np.asarray(m)
    return m[..., :2, :].reshape(m.shape[:-2] + (6,))


def sixd_to_matrix(d6: np.ndarray) -> np.ndarray:
    """Gram-Schmidt on the two rows; exact inverse of matrix_to_6d for rotations."""
    d6 = np.asarray(d6, dtype=np.float64)
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = a1 / np.maximum(np.linalg.norm(a1, axis=-1, keepdims=True), _EPS)
    a2 = a2 - np.sum(b1 * a2, -1, keepdims=True) * b1
    b2 = a2 / np.maximum(np.linalg.norm(a2, axis=-1, keepdims=True), _EPS)
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], -2)


def axis_angle_to_6d(aa: np.ndarray) -> np.ndarray:
    return matrix_to_6d(axis_angle_to_matrix(aa))


def sixd_to_axis_angle(d6: np.ndarray) -> np.ndarray:
    return matrix_to_axis_angle(sixd_to_matrix(d6))


def rot_x(angle) -> np.ndarray:
    return _axis_rot(angle, 0)


def rot_y(angle) -> np.ndarray:
    return _axis_rot(angle, 1)


def rot_z(angle) -> np.ndarray:
    return _axis_rot(angle, 2)


def _axis_rot(angle, axis: int) -> np.ndarray:
    """Rotation by `angle (...)` [rad] about a coordinate axis, (..., 3, 3)."""
    angle = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    m = np.zeros(angle.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m[..., axis, axis] = 1.0
    m[..., i, i] = c
    m[..., j, j] = c
    m[..., i, j] = -s
    m[..., j, i] = s
    return m


def geodesic_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle of the rotation between two matrices [rad], (...)."""
    r = np.swapaxes(a, -1, -2) @ b
    c = (np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


_AXES = {"X": 0, "Y": 1, "Z": 2}


def _euler_axes(order: str) -> tuple[int, int, int]:
    axes = tuple(_AXES.get(c, -1) for c in order.upper())
    if len(axes) != 3 or -1 in axes or len(set(axes)) != 3:
        raise ValueError(f"rotation order {order!r}: use three different axes, e.g. 'ZXY'")
    return axes  # type: ignore[return-value]


def euler_to_matrix(angles: np.ndarray, order: str) -> np.ndarray:
    """`angles (..., 3)` [rad] about the axes of `order` (e.g. 'ZXY'), composed in that order:
    R = R_Z(a0) @ R_X(a1) @ R_Y(a2) (intrinsic rotations, as BVH lists its channels)."""
    angles = np.asarray(angles, dtype=np.float64)
    i, j, k = _euler_axes(order)
    return _axis_rot(angles[..., 0], i) @ _axis_rot(angles[..., 1], j) @ _axis_rot(angles[..., 2], k)


def matrix_to_euler(m: np.ndarray, order: str) -> np.ndarray:
    """Inverse of `euler_to_matrix`: angles (..., 3) [rad], the middle one in [-pi/2, pi/2].
    At gimbal lock (middle angle +-pi/2) the last angle is set to 0."""
    m = np.asarray(m, dtype=np.float64)
    i, j, k = _euler_axes(order)
    e = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0  # cyclic order: +1
    cos_b = np.hypot(m[..., i, i], m[..., i, j])
    b = np.arctan2(e * m[..., i, k], cos_b)
    a = np.arctan2(-e * m[..., j, k], m[..., k, k])
    c = np.arctan2(-e * m[..., i, j], m[..., i, i])
    lock = cos_b < 1e-9
    if np.any(lock):
        # R = R_i(a) R_j(+-pi/2) with c = 0: a from the rows/columns the lock leaves intact.
        a_lock = np.arctan2(e * m[..., k, j], m[..., j, j])
        a = np.where(lock, a_lock, a)
        c = np.where(lock, 0.0, c)
    return np.stack([a, b, c], -1)
