"""The human data's y-up world -> MuJoCo's z-up world.

Human data (marrs): x = the subject's left, y = up, z = forward. Robots and MuJoCo:
x = forward, y = left, z = up. The map is the cyclic permutation (x, y, z)_human ->
(z, x, y)_mujoco: a subject facing +z_human faces +x_mujoco, their left is +y.
"""

from __future__ import annotations

import numpy as np

# Rows pick the human axes that make each MuJoCo axis: p_mujoco = P @ p_human.
P_MUJOCO_HUMAN = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def positions_to_mujoco(p: np.ndarray) -> np.ndarray:
    """(..., 3) human-world positions [m] -> MuJoCo world."""
    p = np.asarray(p)
    return p[..., [2, 0, 1]]


def positions_to_human(p: np.ndarray) -> np.ndarray:
    """(..., 3) MuJoCo-world positions [m] -> human world."""
    p = np.asarray(p)
    return p[..., [1, 2, 0]]


def rotations_to_mujoco(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations in the human world -> the same rotations in MuJoCo's world.

    R_mujoco = P R_human P^T, so a T-pose rest orientation (identity) stays identity:
    the robots' zero pose is a T-pose with world-aligned link frames.
    """
    r = np.asarray(r)
    return r[..., [2, 0, 1], :][..., :, [2, 0, 1]]


def axes_to_human(v: np.ndarray) -> np.ndarray:
    """A direction in MuJoCo's world (e.g. a joint axis) -> the human world."""
    return positions_to_human(v)
