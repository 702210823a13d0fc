"""Batched forward kinematics in torch, with a rest skeleton per sample.

`marrs.kinematics.forward_kinematics` takes one skeleton; the protocol runs thousands of
windows of different subjects at once, so this twin takes offsets (B, 55, 3). Same
conventions: row 0 rotates the body about the pelvis, which sits at the translation row.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from marrs.skeleton import N_JOINTS, N_ROWS, PARENTS, TRANSL_ROW


class Bodies(NamedTuple):
    positions: np.ndarray  # (B, T, 55, 3) world joint positions [m]
    rotations: np.ndarray  # (B, T, 55, 3, 3) global joint orientations


def axis_angle_to_matrix(aa: torch.Tensor) -> torch.Tensor:
    """(..., 3) -> (..., 3, 3), Rodrigues element-wise: R = I + a K + b (v v^T - t^2 I)."""
    x, y, z = aa.unbind(-1)
    t2 = x * x + y * y + z * z
    small = t2 < 1e-8
    t = torch.sqrt(torch.where(small, torch.ones_like(t2), t2))
    a = torch.where(small, 1.0 - t2 / 6.0, torch.sin(t) / t)
    b = torch.where(small, 0.5 - t2 / 24.0, (1.0 - torch.cos(t)) / (t * t))
    m = torch.stack([1 + b * (x * x - t2), b * x * y - a * z, b * x * z + a * y,
                     b * x * y + a * z, 1 + b * (y * y - t2), b * y * z - a * x,
                     b * x * z - a * y, b * y * z + a * x, 1 + b * (z * z - t2)], -1)
    return m.reshape(aa.shape[:-1] + (3, 3))


def forward_kinematics(pose: np.ndarray, offsets: np.ndarray) -> Bodies:
    """Poses (B, T, 56, 3) on skeletons with offsets (B, 55, 3) [m] -> world joints."""
    pose = np.asarray(pose)
    if pose.ndim != 4 or pose.shape[-2:] != (N_ROWS, 3):
        raise ValueError(f"pose must be (B, T, {N_ROWS}, 3), got {pose.shape}")
    if offsets.shape != (pose.shape[0], N_JOINTS, 3):
        raise ValueError(f"offsets must be ({pose.shape[0]}, {N_JOINTS}, 3), got {offsets.shape}")
    p = torch.as_tensor(pose, dtype=torch.float64)
    off = torch.as_tensor(offsets, dtype=torch.float64)[:, None]  # (B, 1, 55, 3)
    local = axis_angle_to_matrix(p[..., :N_JOINTS, :])  # (B, T, 55, 3, 3)
    rot, pos = [local[..., 0, :, :]], [p[..., TRANSL_ROW, :]]
    for j in range(1, N_JOINTS):
        q = PARENTS[j]
        rot.append(rot[q] @ local[..., j, :, :])
        pos.append(pos[q] + (rot[q] * off[..., j, None, :]).sum(-1))
    return Bodies(torch.stack(pos, -2).numpy(), torch.stack(rot, -3).numpy())
