"""Finger mapping: human finger joint rotations -> robot finger joints, no IK.

Each robot finger joint takes the flexion of one or more human finger joints (grouped
fingers average them): the axis-angle rows of those joints projected on the flexion axis,
scaled, offset and clipped to the joint's range.
"""

from __future__ import annotations

import numpy as np

from marrs.skeleton import JOINT_INDEX
from retarget.robots import Robot


class HandMapper:
    def __init__(self, robot: Robot):
        fingers = robot.body_map.fingers
        self.robot = robot
        self.qpos_index = np.array([robot.qpos_index[robot.joint_index(f.joint)]
                                    for f in fingers], dtype=int)
        self.robot_index = np.array([robot.joint_index(f.joint) for f in fingers], dtype=int)
        # (J, 55) averaging weights over human rows, (J, 3) axes.
        self._weights = np.zeros((len(fingers), 55))
        for i, f in enumerate(fingers):
            for h in f.human:
                self._weights[i, JOINT_INDEX[h]] = 1.0 / len(f.human)
        self._axes = np.array([f.axis for f in fingers]).reshape(-1, 3)
        self._scale = np.array([f.scale for f in fingers])
        self._offset = np.array([f.offset for f in fingers])
        lim = robot.joint_limits[self.robot_index] if len(fingers) else np.zeros((0, 2))
        self._lo, self._hi = lim[:, 0], lim[:, 1]

    def __len__(self) -> int:
        return len(self.qpos_index)

    def __call__(self, pose: np.ndarray) -> np.ndarray:
        """Finger joint angles (..., J) [rad] from poses (..., 56, 3)."""
        pose = np.asarray(pose)
        # (..., J, 3) weighted sum of the rows, then the flexion component.
        rows = np.einsum("jr,...rk->...jk", self._weights, pose[..., :55, :])
        flex = np.einsum("...jk,jk->...j", rows, self._axes)
        return np.clip(self._scale * flex + self._offset, self._lo, self._hi)
