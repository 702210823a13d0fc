"""Retargeting quality: keypoint error after scaling, jitter, limit violations."""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from retarget.retargeter import Trajectory
from retarget.robots import Robot

KEYPOINTS = ("head", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
             "left_foot", "right_foot")


class Quality(NamedTuple):
    keypoint_error: float  # mean distance robot <-> scaled human keypoint / robot height
    keypoint_error_m: float  # the same [m]
    jitter: float  # RMS joint acceleration [rad/s^2]
    limit_violations: int  # joint values outside the MJCF ranges

    def as_dict(self) -> dict[str, float]:
        return self._asdict()


def frame_positions(robot: Robot, qpos: np.ndarray) -> np.ndarray:
    """World positions (T, F, 3) of the body-map frames for configurations (T, nq)."""
    m = robot.model
    d = mujoco.MjData(m)
    frames = robot.body_map.frames
    ids = [(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY if f.type == "body"
                              else mujoco.mjtObj.mjOBJ_SITE, f.frame), f.type) for f in frames]
    out = np.empty((len(qpos), len(frames), 3))
    for t, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for i, (k, kind) in enumerate(ids):
            out[t, i] = d.xpos[k] if kind == "body" else d.site_xpos[k]
    return out


def keypoint_error(robot: Robot, traj: Trajectory) -> tuple[float, float]:
    """Mean keypoint distance (normalised by robot height, and in [m])."""
    total, n = _keypoint_sums(robot, traj)
    m = total / n if n else float("nan")
    return m / robot.height, m


def _keypoint_sums(robot: Robot, traj: Trajectory) -> tuple[float, int]:
    """(sum of the keypoint distances [m], how many) over a trajectory's frames."""
    frames = robot.body_map.frames
    sel = [i for i, f in enumerate(frames) if f.human in KEYPOINTS]
    pos = frame_positions(robot, traj.qpos(robot))
    err = np.linalg.norm(pos[:, sel] - traj.targets[:, sel], axis=-1)
    return float(err.sum()), err.size


def jitter(q: np.ndarray, fps: float) -> float:
    """RMS joint acceleration [rad/s^2] of a trajectory (T, n) by second differences."""
    q = np.asarray(q)
    if len(q) < 3:
        return 0.0
    acc = np.diff(q, n=2, axis=0) * fps**2
    return float(np.sqrt(np.mean(acc**2)))


def limit_violations(robot: Robot, q: np.ndarray) -> int:
    lo, hi = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    return int(np.sum((q < lo) | (q > hi)))


def evaluate(robot: Robot, traj: Trajectory) -> Quality:
    acc = QualityAccumulator(robot, traj.fps)
    acc.add(traj)
    return acc.result()


class QualityAccumulator:
    """`evaluate` over a trajectory that comes in consecutive chunks (`add` each, then
    `result()`), in memory that does not grow with its length: the same figures as
    `evaluate` of the chunks joined."""

    def __init__(self, robot: Robot, fps: float):
        self.robot, self.fps = robot, fps
        self._err, self._n_err = 0.0, 0
        self._acc2, self._n_acc = 0.0, 0
        self._violations = 0
        self._tail = np.zeros((0, robot.n_joints))  # the last two frames, for the accelerations

    def add(self, traj: Trajectory) -> None:
        total, n = _keypoint_sums(self.robot, traj)
        self._err += total
        self._n_err += n
        q = np.concatenate([self._tail, np.asarray(traj.q, dtype=np.float64)])
        if len(q) >= 3:
            acc = np.diff(q, n=2, axis=0) * self.fps**2
            self._acc2 += float(np.sum(acc**2))
            self._n_acc += acc.size
        self._tail = q[-2:]
        self._violations += limit_violations(self.robot, traj.q)

    def result(self) -> Quality:
        m = self._err / self._n_err if self._n_err else float("nan")
        jit = float(np.sqrt(self._acc2 / self._n_acc)) if self._n_acc else 0.0
        return Quality(m / self.robot.height, m, jit, self._violations)
