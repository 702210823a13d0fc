"""The simulated robot's joint controllers: position servos, with a torque feed-forward on
the robots whose real joint controllers take one.

A position servo alone (MuJoCo `position`: kp (target - q) - kv qdot) gives a joint
torque only by missing its target: holding a 35-70 kg robot up on its feet, the ankles
and hips sag by 0.02-0.1 rad, the body leans, the lean needs more torque, and the
humanoid, the G1 and the H1 tip over standing still on their standing pose (measured:
docs/retarget.md, "Balance"). Their real joint controllers are not bare position servos:
Unitree's (G1, H1) low-level command is q, dq, kp, kd and a torque tau per joint, and a
standing controller sends the static torques of the pose as tau.

`Feedforward` does that on the measured state (joint encoders, the root's orientation as
an IMU gives it, which feet touch the floor): the generalized gravity force of the
measured pose, g = m_total g J_com^T, is carried by the feet on the floor (one wrench
each at the foot body, the least-norm split that balances the floating root's six
rows), and what is left on the joints, tau = g - J_feet^T f, is the torque each joint
must give to hold the pose still. Each joint's motor adds it to its servo's torque, so
the joint gives kp (target - q) - kv qdot + tau: a PD with torque feed-forward, the sum
within the actuator's force range. (Moving the servo's target by tau / kp instead fails
where it matters: a straight knee's target cannot go past the joint's range.) No force
acts anywhere but at the joints; with no foot on the floor (a fall, a jump) there is
nothing to stand on and no feed-forward. On the body map: `"torque_feedforward": true`.

Static torques hold a pose, not a motion: where the servos lag and the joints give, a
hug's lean carries the body 3-9 cm past the commanded CoM and over a sole's edge
(measured on the G1, docs/retarget.md). `ComTracking` closes that loop on the same
measured state: the CoM's position and velocity relative to the stance soles against
those of the commanded pose (the retargeted joints and root, through the kinematics),
and a CoM acceleration back, a = -kp e - kd e', which the feed-forward asks of the feet
as one more term of the generalized force to balance, m J_com^T a: the ankles and hips
push the CoM back toward where it was commanded.
"""

from __future__ import annotations

import mujoco
import numpy as np

from retarget.balance import find_feet
from sim.physics import Physics

SUPPORT_GAP = 0.01  # [m] a foot whose sole is this near the floor still carries its share


class Stance:
    """The robot's feet as its sensors see them: which touch the floor (foot contact
    switches), where their soles are (joint encoders and the IMU through the kinematics)."""

    def __init__(self, scene, physics: Physics):
        m = scene.model
        self.model, self.physics, self.floor = m, physics, scene.floor_geom
        feet = find_feet(scene.robot)
        self.bodies = [m.body(f.body).id for f in feet]
        self.foot_of = {g: i for i, b in enumerate(self.bodies) for g in range(m.ngeom)
                        if m.geom_bodyid[g] == b}
        self.sole = [f.sole.mean(0) for f in feet]  # each sole's centre in its foot frame [m]
        self.sole_pts = [f.sole for f in feet]
        self.floor_z = float(physics.data.geom_xpos[self.floor, 2]) if self.floor is not None else 0.0
        # half the sole's extents along the foot's x and y [m]: how far its centre of
        # pressure can move, so what moment about each axis it can take per newton
        half = [np.ptp(f.sole[:, :2], axis=0) / 2 for f in feet]
        self.reach = [np.array([h[1], h[0], h.min()]) for h in half]  # about x, y, z

    def on_floor(self) -> list[int]:
        """The feet in support now: touching the floor, or with a sole within SUPPORT_GAP
        of it. A standing foot's edge lifts a few millimetres as the body sways; counted
        off at once, the whole weight's moment would land on the other ankle and roll
        the robot over that foot's edge (measured: the G1 in a hug, docs/retarget.md)."""
        touching = {self.foot_of[g] for pair in self.physics.contacts() if self.floor in pair
                    for g in pair if g in self.foot_of}
        d = self.physics.data
        near = {i for i, b in enumerate(self.bodies)
                if float(np.min((d.xpos[b] + self.sole_pts[i] @ d.xmat[b].reshape(3, 3).T)[:, 2]))
                < self.floor_z + SUPPORT_GAP}
        return sorted(touching | near)

    def sole_centre(self, d: mujoco.MjData, i: int) -> np.ndarray:
        b = self.bodies[i]
        return d.xpos[b] + d.xmat[b].reshape(3, 3) @ self.sole[i]


class ComTracking:
    """A CoM acceleration [m/s^2] (world x, y) back toward the commanded CoM, both taken
    relative to the stance soles' centre in the stance's heading (so where the robot was
    set down, and which way it faces, do not count): a = -kp e - kd e', capped at a_max.
    kp [1/s^2], kd [1/s], a_max: chosen on the 24 test clips of `reactor bench balance`
    (docs/retarget.md, "The CoM's tracking")."""

    def __init__(self, scene, physics: Physics, stance: Stance, kp: float = 50.0, kd: float = 14.0,
                 a_max: float = 8.0):
        self.model, self.physics, self.stance = scene.model, physics, stance
        self.kp, self.kd, self.a_max = kp, kd, a_max
        self.root = scene.model.body(scene.robot.body_map.root).id
        self._cmd = mujoco.MjData(scene.model)  # the commanded pose's kinematics
        self._prev: tuple | None = None  # (stance feet, commanded CoM offset in the stance frame [m])

    def _frame(self, d: mujoco.MjData, on: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """(centre of the stance soles, xy [m]; rotation world -> stance heading (2, 2))."""
        st = self.stance
        centre = np.mean([st.sole_centre(d, i) for i in on], axis=0)[:2]
        x = np.sum([d.xmat[st.bodies[i]].reshape(3, 3)[:2, 0] for i in on], axis=0)
        c, s = x / max(float(np.linalg.norm(x)), 1e-9)
        return centre, np.array([[c, s], [-s, c]])

    def acceleration(self, q: np.ndarray, root: tuple[np.ndarray, np.ndarray], dt: float, on: list[int],
                     com: np.ndarray, vcom: np.ndarray) -> np.ndarray:
        """For the commanded joints `q` and root (pos, quat), `dt` [s] after the previous
        command, the feet `on` the floor and the measured CoM and its velocity (world)."""
        ph, d = self.physics, self._cmd
        d.qpos[:] = ph.qpos_with(q, *root)
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        centre_c, rot_c = self._frame(d, on)
        r_cmd = rot_c @ (d.subtree_com[self.root][:2] - centre_c)
        centre, rot = self._frame(ph.data, on)
        key = tuple(on)
        v_cmd = ((r_cmd - self._prev[1]) / dt if self._prev is not None and self._prev[0] == key
                 and dt > 0 else np.zeros(2))
        self._prev = (key, r_cmd)
        e = rot @ (com[:2] - centre) - r_cmd
        e_dot = rot @ vcom[:2] - v_cmd
        a = -self.kp * e - self.kd * e_dot
        n = float(np.linalg.norm(a))
        if n > self.a_max:
            a *= self.a_max / n
        return rot.T @ a

    def reset(self) -> None:
        self._prev = None


class Feedforward:
    """Servo targets with the static torques of the measured pose (see the module doc)."""

    def __init__(self, scene, physics: Physics, stance: Stance | None = None):
        m = scene.model
        robot = scene.robot
        self.model, self.physics = m, physics
        self.stance = stance or Stance(scene, physics)
        self.root = m.body(robot.body_map.root).id
        self.root_dof = int(m.jnt_dofadr[m.body_jntadr[self.root]])
        self.mass = float(m.body_subtreemass[self.root])
        self.weight = self.mass * float(-m.opt.gravity[2])  # [N]
        act = physics.actuators
        self.dof = physics.dofs
        self._jc = np.zeros((3, m.nv))
        self._jp = np.zeros((3, m.nv))
        self._jr = np.zeros((3, m.nv))
        self.lo, self.hi = np.where(m.actuator_forcelimited[act, None] > 0, m.actuator_forcerange[act],
                                    [-np.inf, np.inf]).T
        self.last = np.zeros(len(act))  # the feed-forward torques last sent [N m]
        self.tracking = ComTracking(scene, physics, self.stance)

    def torques(self, q: np.ndarray | None = None, root: tuple | None = None, dt: float = 0.0) -> np.ndarray:
        """The joints' static torques [N m] of the state now (robot joint order). The
        weight is split between the feet on the floor as a wrench at each sole's centre,
        the least one that balances the root, each foot's moment about its axes counted
        against what that foot can take (its load times how far its centre of pressure
        can move: a lightly loaded foot is not asked for the moment of a loaded one, and a
        sideways lean is carried by the feet's loads, not by ankle moments a narrow sole
        cannot take); the loads come from the split before (twice, from an even one).
        With the commanded joints `q` and root pose `root` (`dt` [s] after the previous
        command), the CoM's tracking adds m J_com^T a (ComTracking)."""
        m, d, st = self.model, self.physics.data, self.stance
        on = st.on_floor()
        if not on:
            self.tracking.reset()
            return np.zeros(len(self.dof))
        mujoco.mj_jacSubtreeCom(m, d, self._jc, self.root)
        g = self.weight * self._jc[2]
        if q is not None and root is not None:
            a = self.tracking.acceleration(q, root, dt, on, d.subtree_com[self.root], self._jc @ d.qvel)
            g = g + self.mass * (a[0] * self._jc[0] + a[1] * self._jc[1])
        jac = []
        for i in on:
            mujoco.mj_jac(m, d, self._jp, self._jr, st.sole_centre(d, i), st.bodies[i])
            rot = d.xmat[st.bodies[i]].reshape(3, 3)
            jac += [self._jp.copy(), rot.T @ self._jr]  # moments in the foot's frame
        j = np.vstack(jac)
        a = j[:, self.root_dof:self.root_dof + 6].T
        load = np.full(len(on), self.weight / len(on))
        for _ in range(2):
            w = np.concatenate([np.r_[np.full(3, self.weight), st.reach[i] * max(fz, 0.05 * self.weight)]
                                for i, fz in zip(on, load, strict=True)])
            f = w * np.linalg.lstsq(a * w, g[self.root_dof:self.root_dof + 6], rcond=None)[0]
            load = f.reshape(-1, 6)[:, 2]
        return (g - j.T @ f)[self.dof]

    def command(self, q: np.ndarray | None = None, root: tuple | None = None, dt: float = 0.0) -> np.ndarray:
        """The feed-forward of the state now (and of the CoM's tracking, given the commanded
        `q` and `root` (pos, quat), `dt` [s] after the previous command), within what each
        actuator has left of its force range after its servo's last torque; -> the
        torques sent [N m]."""
        tau = self.torques(q, root, dt)
        force = self.physics.actuator_forces()
        self.last = np.clip(tau, self.lo - np.minimum(force, 0), self.hi - np.maximum(force, 0))
        self.physics.set_joint_torques(self.last)
        return self.last

class Servos:
    """The simulated robot's joint servos: `command(q)` each control tick, `relax()` when
    torque is off. With a free root, on a robot whose body map asks for it
    (`torque_feedforward`), the torque feed-forward; else position servos on the
    commands alone (a pinned root carries the weight)."""

    def __init__(self, scene, physics: Physics, free: bool):
        self.physics = physics
        self.ff = (Feedforward(scene, physics) if free and scene.robot.body_map.torque_feedforward
                   else None)

    def command(self, q: np.ndarray, root: tuple | None = None, dt: float = 0.0) -> None:
        """Servo targets `q` [rad]; with the commanded root pose `root` (pos, quat) and the
        time since the previous command `dt` [s], the feed-forward tracks the CoM too."""
        self.physics.set_controls(q)
        if self.ff is not None:
            self.ff.command(q, root, dt)

    def relax(self) -> None:
        """Torque off: the servos follow the joints (only damping), no feed-forward."""
        p = self.physics
        p.set_controls(p.joint_positions())
        if self.ff is not None:
            p.set_joint_torques(np.zeros(len(self.ff.dof)))
            self.ff.tracking.reset()
