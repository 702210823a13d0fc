"""A motion read from mocap, in the ReGenNet layout at 30 fps; resampling and grounding."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from marrs.errors import MocapError
from marrs.kinematics import forward_kinematics
from marrs.rotations import axis_angle_to_quaternion, quaternion_to_axis_angle
from marrs.skeleton import JOINT_INDEX, N_JOINTS, N_ROWS, TRANSL_ROW, Skeleton

FPS = 30.0


@dataclass(frozen=True)
class MocapClip:
    pose: np.ndarray  # (T, 56, 3) float32: 55 axis-angle rows [rad] + root [m], at `fps`
    fps: float
    source: str
    info: dict = field(default_factory=dict)  # what was read and how (map, unit, axes, ...)


def slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions (..., 4) with weights w (...) in [0, 1]."""
    dot = np.sum(q0 * q1, -1)
    q1 = np.where(dot[..., None] < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    near = theta < 1e-6
    s = np.sin(np.where(near, 1.0, theta))
    a = np.where(near, 1.0 - w, np.sin((1.0 - w) * theta) / s)
    b = np.where(near, w, np.sin(w * theta) / s)
    q = a[..., None] * q0 + b[..., None] * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def resample(pose: np.ndarray, times: np.ndarray, fps: float = FPS) -> np.ndarray:
    """Poses (T, 56, 3) at `times` [s] (increasing) -> poses on the grid t0 + k / fps up to
    the last time: rotations by slerp, the root linearly."""
    pose = np.asarray(pose, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64)
    if len(times) != len(pose) or len(pose) == 0:
        raise MocapError(f"{len(pose)} poses but {len(times)} times")
    if np.any(np.diff(times) <= 0):
        raise MocapError("frame times must increase")
    n = int(np.floor((times[-1] - times[0]) * fps + 1e-3)) + 1  # a file's rounded Frame Time
    grid = times[0] + np.arange(n) / fps
    i = np.clip(np.searchsorted(times, grid, side="right") - 1, 0, len(times) - 1)
    j = np.minimum(i + 1, len(times) - 1)
    span = np.where(j > i, times[j] - times[i], 1.0)
    w = np.clip((grid - times[i]) / span, 0.0, 1.0)
    q = axis_angle_to_quaternion(pose[:, :N_JOINTS])
    out = np.empty((n, N_ROWS, 3))
    out[:, :N_JOINTS] = quaternion_to_axis_angle(slerp(q[i], q[j], np.repeat(w[:, None], N_JOINTS, 1)))
    out[:, TRANSL_ROW] = (1 - w)[:, None] * pose[i, TRANSL_ROW] + w[:, None] * pose[j, TRANSL_ROW]
    return out


def ground_shift(pose: np.ndarray, skeleton: Skeleton | None = None) -> float:
    """Height [m] to add to the root so the lowest foot sole of the first frame is on y = 0
    (the floor of the synthetic data), on the project's skeleton."""
    skeleton = skeleton or Skeleton.default()
    pos = forward_kinematics(np.asarray(pose[0], dtype=np.float64), skeleton).positions
    feet = [JOINT_INDEX[f"{s}_{j}"] for s in ("left", "right") for j in ("ankle", "foot")]
    return float(0.015 * skeleton.scale - pos[feet, 1].min())  # the sole 1.5 cm below the joints
