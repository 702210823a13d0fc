"""A small wrapper around MjModel/MjData with named accessors that return copies.

Joint values come and go in the robot's joint order; nothing outside this file indexes
qpos or ctrl by hand.
"""

from __future__ import annotations

import mujoco
import numpy as np

from retarget.robots import Robot
from sim.errors import SimError


class Physics:
    def __init__(self, model: mujoco.MjModel, robot: Robot):
        self.model = model
        self.data = mujoco.MjData(model)
        self.robot = robot
        names = robot.joint_names
        m = model
        self._qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in names])
        self._dof = np.array([m.jnt_dofadr[m.joint(n).id] for n in names])
        # The actuator driving each joint (a scene adds none before the robot's).
        drives = {int(m.actuator_trnid[a, 0]): a for a in range(m.nu)
                  if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT}
        self._act = np.array([drives[m.joint(n).id] for n in names])
        root = m.body(robot.body_map.root).id
        jnt = m.body_jntadr[root]
        if jnt < 0 or m.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise SimError(f"robot root {robot.body_map.root!r} has no free joint")
        self._root_q = m.jnt_qposadr[jnt]
        self._root_v = m.jnt_dofadr[jnt]
        self._root_body = root
        mujoco.mj_forward(m, self.data)

    @property
    def actuators(self) -> np.ndarray:
        """The actuator of each joint (robot joint order)."""
        return self._act.copy()

    @property
    def dofs(self) -> np.ndarray:
        """The velocity index of each joint (robot joint order)."""
        return self._dof.copy()

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self._qpos].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.data.qvel[self._dof].copy()

    def controls(self) -> np.ndarray:
        return self.data.ctrl[self._act].copy()

    def root_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Root position (3,) [m] and quaternion (4,) w, x, y, z."""
        q = self.data.qpos[self._root_q:self._root_q + 7]
        return q[:3].copy(), q[3:].copy()

    def body_position(self, name: str) -> np.ndarray:
        return self.data.body(name).xpos.copy()

    def geom_position(self, geom: int) -> np.ndarray:
        return self.data.geom_xpos[geom].copy()

    def root_up(self) -> np.ndarray:
        """The root body's z axis in the world."""
        return self.data.xmat[self._root_body].reshape(3, 3)[:, 2].copy()

    def set_controls(self, q: np.ndarray) -> None:
        """Position targets [rad] in robot joint order."""
        self.data.ctrl[self._act] = q

    def set_joint_torques(self, tau: np.ndarray) -> None:
        """Torques [N m] the joints' motors add to their servos' (robot joint order): a
        joint torque acts between the two bodies the joint links, nowhere else."""
        self.data.qfrc_applied[self._dof] = tau

    def actuator_forces(self) -> np.ndarray:
        """The servos' torques [N m] at the last step (robot joint order)."""
        return self.data.actuator_force[self._act].copy()

    def set_joint_positions(self, q: np.ndarray) -> None:
        self.data.qpos[self._qpos] = q
        self.data.qvel[self._dof] = 0.0

    def set_root_pose(self, pos: np.ndarray, quat: np.ndarray) -> None:
        self.data.qpos[self._root_q:self._root_q + 3] = pos
        self.data.qpos[self._root_q + 3:self._root_q + 7] = quat

    def pin_root(self, pos: np.ndarray, quat: np.ndarray) -> None:
        """Hold the root kinematically at (pos, quat), at rest."""
        self.set_root_pose(pos, quat)
        self.data.qvel[self._root_v:self._root_v + 6] = 0.0

    def set_mocap(self, pos: np.ndarray, quat: np.ndarray) -> None:
        self.data.mocap_pos[:] = pos
        self.data.mocap_quat[:] = quat

    def qpos(self) -> np.ndarray:
        return self.data.qpos.copy()

    def qpos_with(self, q: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
        """The state's qpos with the robot's joints at `q` [rad] and its root at (pos, quat)."""
        out = self.data.qpos.copy()
        out[self._qpos] = q
        out[self._root_q:self._root_q + 3] = pos
        out[self._root_q + 3:self._root_q + 7] = quat
        return out

    def forward(self) -> None:
        mujoco.mj_forward(self.model, self.data)

    def step(self, n: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep=n)

    def contacts(self) -> list[tuple[int, int]]:
        """Geom pairs in contact now."""
        c = self.data.contact
        return [(int(c.geom1[i]), int(c.geom2[i])) for i in range(self.data.ncon)]
