"""Forward kinematics of the SMPL-X topology on a rest skeleton (numpy)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from marrs.rotations import axis_angle_to_matrix
from marrs.skeleton import N_JOINTS, N_ROWS, PARENTS, TRANSL_ROW, Skeleton


class FKResult(NamedTuple):
    positions: np.ndarray  # (..., 55, 3) world joint positions [m]
    rotations: np.ndarray  # (..., 55, 3, 3) world (global) joint orientations


def forward_kinematics(pose: np.ndarray, skeleton: Skeleton | None = None,
                       local_rotations: np.ndarray | None = None) -> FKResult:
    """Joint positions and global rotations of poses `(..., 56, 3)`.

    Row 0 rotates the whole body about the pelvis, which sits at the translation row.
    Pass `local_rotations (..., 55, 3, 3)` to skip the axis-angle conversion.
    """
    pose = np.asarray(pose)
    if pose.shape[-2:] != (N_ROWS, 3):
        raise ValueError(f"pose must have shape (..., {N_ROWS}, 3), got {pose.shape}")
    skeleton = skeleton or Skeleton.default()
    if local_rotations is None:
        local_rotations = axis_angle_to_matrix(pose[..., :N_JOINTS, :])
    lead = pose.shape[:-2]
    rot = np.empty(lead + (N_JOINTS, 3, 3))
    pos = np.empty(lead + (N_JOINTS, 3))
    rot[..., 0, :, :] = local_rotations[..., 0, :, :]
    pos[..., 0, :] = pose[..., TRANSL_ROW, :]
    off = skeleton.offsets
    for j in range(1, N_JOINTS):
        p = PARENTS[j]
        rot[..., j, :, :] = rot[..., p, :, :] @ local_rotations[..., j, :, :]
        pos[..., j, :] = pos[..., p, :] + rot[..., p, :, :] @ off[j]
    return FKResult(pos, rot)

