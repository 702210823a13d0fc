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


class StreamResampler:
    """Live poses at their own times -> poses on a fixed grid of `fps` (the first sample's
    time + k / fps), interpolated between the samples either side of each grid time (slerp;
    the root linearly), so a grid frame comes out when the first sample after it arrives.

    `push` returns [(k, t_k, pose)]. Across a silence longer than `max_gap` [s] nothing is
    interpolated: the next sample lands on the next grid point, and k jumps with the time,
    so a consumer sees the gap. A clock that runs backwards by more than `max_gap` (a
    restarted sender) starts a new grid whose k leaps by `restart_jump`. A sample within
    1 % of a period of a grid time is used as it is (a float32 sender clock is not
    interpolated across).
    """

    def __init__(self, fps: float = FPS, max_gap: float = 0.5, restart_jump: int = 1000):
        self.fps, self.max_gap, self.restart_jump = fps, max_gap, restart_jump
        self._t0: float | None = None
        self._k0 = 0
        self._next = 0  # next grid index to emit
        self._last: tuple[float, np.ndarray] | None = None

    def push(self, t: float, pose: np.ndarray) -> list[tuple[int, float, np.ndarray]]:
        pose = np.asarray(pose, dtype=np.float64)
        if self._last is not None and t < self._last[0] - self.max_gap:
            self._k0 = self._k0 + self._next + self.restart_jump
            self._t0 = None
        if self._t0 is None:
            self._t0, self._next, self._last = t, 1, (t, pose)
            return [(self._k0, t, pose)]
        t_last, p_last = self._last
        if t <= t_last:
            return []  # not newer than what was already used
        out = []
        grid = lambda k: self._t0 + k / self.fps  # noqa: E731
        if t - t_last > self.max_gap:
            self._next = max(self._next, int(np.ceil((t - self._t0) * self.fps - 1e-6)))
            out.append((self._k0 + self._next, grid(self._next), pose))
            self._next += 1
        else:
            snap = 0.01 / self.fps  # a sample this close to a grid time is taken as it is
            while grid(self._next) <= t + snap:
                g = grid(self._next)
                w = (g - t_last) / (t - t_last)
                p = pose if t - g <= snap else p_last if g - t_last <= snap else _blend(p_last, pose, w)
                out.append((self._k0 + self._next, g, p))
                self._next += 1
        self._last = (t, pose)
        return out


def _blend(a: np.ndarray, b: np.ndarray, w: float) -> np.ndarray:
    """Pose between a and b (56, 3) at weight w of b."""
    qa = axis_angle_to_quaternion(a[:N_JOINTS])
    qb = axis_angle_to_quaternion(b[:N_JOINTS])
    out = np.empty_like(a)
    out[:N_JOINTS] = quaternion_to_axis_angle(slerp(qa, qb, np.full(N_JOINTS, w)))
    out[TRANSL_ROW] = (1 - w) * a[TRANSL_ROW] + w * b[TRANSL_ROW]
    return out
