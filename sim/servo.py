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


class Feedforward:
    """Servo targets with the static torques of the measured pose (see the module doc)."""

    def __init__(self, scene, physics: Physics, stance: Stance | None = None):
        m = scene.model
        robot = scene.robot
        self.model, self.physics = m, physics
        self.stance = stance or Stance(scene, physics)
        self.root = m.body(robot.body_map.root).id
        self.root_dof = int(m.jnt_dofadr[m.body_jntadr[self.root]])
        self.weight = float(m.body_subtreemass[self.root] * -m.opt.gravity[2])
        act = physics.actuators
        self.dof = physics.dofs
        self._jc = np.zeros((3, m.nv))
        self._jp = np.zeros((3, m.nv))
        self._jr = np.zeros((3, m.nv))
        self.lo, self.hi = np.where(m.actuator_forcelimited[act, None] > 0, m.actuator_forcerange[act],
                                    [-np.inf, np.inf]).T
        self.last = np.zeros(len(act))  # the feed-forward torques last sent [N m]

    def torques(self) -> np.ndarray:
        """The joints' static torques [N m] of the state now (robot joint order). The
        weight is split between the feet on the floor as a wrench at each sole's centre,
        the least one that balances the root, each foot's moment about its axes counted
        against what that foot can take (its load times how far its centre of pressure
        can move: a lightly loaded foot is not asked for the moment of a loaded one, and a
        sideways lean is carried by the feet's loads, not by ankle moments a narrow sole
        cannot take); the loads come from the split before (twice, from an even one)."""
        m, d, st = self.model, self.physics.data, self.stance
        on = st.on_floor()
        if not on:
            return np.zeros(len(self.dof))
        mujoco.mj_jacSubtreeCom(m, d, self._jc, self.root)
        g = self.weight * self._jc[2]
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

    def command(self) -> np.ndarray:
        """The feed-forward of the state now, within what each actuator has left of its
        force range after its servo's last torque; -> the torques sent [N m]."""
        tau = self.torques()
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

    def command(self, q: np.ndarray) -> None:
        self.physics.set_controls(q)
        if self.ff is not None:
            self.ff.command()

    def relax(self) -> None:
        """Torque off: the servos follow the joints (only damping), no feed-forward."""
        p = self.physics
        p.set_controls(p.joint_positions())
        if self.ff is not None:
            p.set_joint_torques(np.zeros(len(self.ff.dof)))
