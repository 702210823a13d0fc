"""Torch twins of the rotation conversions the model needs (same conventions as
marrs.rotations: matrices act on column vectors, 6D = the first two rows)."""

from __future__ import annotations

import torch


def axis_angle_to_matrix(aa: torch.Tensor) -> torch.Tensor:
    theta2 = (aa * aa).sum(-1)[..., None, None]
    small = theta2 < 1e-12
    theta = torch.sqrt(torch.where(small, torch.ones_like(theta2), theta2))
    a = torch.where(small, 1.0 - theta2 / 6.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24.0, (1.0 - torch.cos(theta)) / (theta * theta))
    x, y, z = aa.unbind(-1)
    o = torch.zeros_like(x)
    k = torch.stack([o, -z, y, z, o, -x, -y, x, o], -1).reshape(aa.shape[:-1] + (3, 3))
    eye = torch.eye(3, dtype=aa.dtype, device=aa.device)
    return eye + a * k + b * (k @ k)


def matrix_to_6d(m: torch.Tensor) -> torch.Tensor:
    return m[..., :2, :].reshape(m.shape[:-2] + (6,))


def sixd_to_matrix(d6: torch.Tensor) -> torch.Tensor:
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = torch.nn.functional.normalize(a1, dim=-1, eps=1e-8)
    b2 = torch.nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1, eps=1e-8)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], -2)


_EPS = 1e-8  # as marrs.rotations


def axis_angle_to_6d(aa: torch.Tensor) -> torch.Tensor:
    return matrix_to_6d(axis_angle_to_matrix(aa))


def matrix_to_quaternion(m: torch.Tensor) -> torch.Tensor:
    """Shepperd's method (marrs.rotations.matrix_to_quaternion): the best-conditioned of
    four formulas per element; (w, x, y, z) with w >= 0."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    cand = torch.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22,
                        1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = cand.argmax(-1, keepdim=True)  # the first maximum, as numpy's argmax
    r = torch.sqrt(torch.clamp(cand.gather(-1, best)[..., 0], min=_EPS))
    s = 0.5 / r
    d21, d02, d10 = m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]
    s21, s02, s10 = m[..., 2, 1] + m[..., 1, 2], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 0] + m[..., 0, 1]
    h = 0.5 * r
    q = torch.stack([d21 * s, d02 * s, d10 * s, h, s10 * s, s02 * s, s21 * s], -1)  # distinct entries
    rows = torch.tensor([[3, 0, 1, 2], [0, 3, 4, 5], [1, 4, 3, 6], [2, 5, 6, 3]], device=m.device)
    q = q.gather(-1, rows[best[..., 0]])  # (..., 4): the row of the chosen formula
    q = q / torch.linalg.norm(q, dim=-1, keepdim=True)
    return torch.where(q[..., :1] < 0, -q, q)


def quaternion_to_axis_angle(q: torch.Tensor) -> torch.Tensor:
    """atan2-based, exact near 0 and pi; angles in [0, pi] (marrs.rotations)."""
    q = torch.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = torch.linalg.norm(v, dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(s, q[..., :1])
    small = s < 1e-8
    factor = torch.where(small, 2.0 / torch.clamp(q[..., :1], min=_EPS),
                         angle / torch.where(small, torch.ones_like(s), s))
    return v * factor


def sixd_to_axis_angle(d6: torch.Tensor) -> torch.Tensor:
    return quaternion_to_axis_angle(matrix_to_quaternion(sixd_to_matrix(d6)))
