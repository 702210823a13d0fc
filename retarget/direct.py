"""The fast fallback: robot joint angles straight from human joint rotations, no IK.

Each robot joint reads the rotation across a chain of human joints (relative to the
chain's parent), as an axis-angle vector projected on the joint's axis in the robot's
calibration T-pose, added to the joint's angle there (the human rest pose is that T-pose). Exact for one-axis joints that match
a human hinge (knees, elbows of a human-like robot), approximate for chains of axes;
the root follows the scaled pelvis.
"""

from __future__ import annotations

import mujoco
import numpy as np

from marrs.rotations import matrix_to_axis_angle
from marrs.skeleton import JOINT_INDEX, PARENTS
from retarget.frames import axes_to_human
from retarget.robots import Robot


class DirectMapper:
    def __init__(self, robot: Robot):
        m = robot.model
        d = mujoco.MjData(m)
        d.qpos[:] = robot.q_calibration
        mujoco.mj_kinematics(m, d)
        self.robot = robot
        items = list(robot.body_map.direct.items())
        self.robot_index = np.array([robot.joint_index(j) for j, _ in items], dtype=int)
        self.chains = [(PARENTS[JOINT_INDEX[c[0]]], JOINT_INDEX[c[-1]]) for _, c in items]
        jids = robot.joint_ids[self.robot_index]
        self.axes = axes_to_human(d.xaxis[jids]) if len(jids) else np.zeros((0, 3))
        self.q0 = robot.q_calibration[robot.qpos_index]
        self.human_joints = tuple(sorted({j for c in self.chains for j in c if j >= 0}))

    def __call__(self, rotations: np.ndarray) -> np.ndarray:
        """Angles (n,) in robot joint order from global human rotations (55, 3, 3).

        Joints without a direct mapping stay at their calibration angle.
        """
        q = self.q0.copy()
        if not len(self.robot_index):
            return q
        base = np.stack([rotations[a] if a >= 0 else np.eye(3) for a, _ in self.chains])
        tip = np.stack([rotations[b] for _, b in self.chains])
        rel = np.swapaxes(base, -1, -2) @ tip
        aa = matrix_to_axis_angle(rel)
        q[self.robot_index] += np.einsum("jk,jk->j", aa, self.axes)
        lim = self.robot.joint_limits
        return np.clip(q, lim[:, 0], lim[:, 1])
