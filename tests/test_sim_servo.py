"""The simulated robot's joint servos (sim/servo.py): position servos with the static
torques of the measured pose as feed-forward, on the robots whose joint controllers take
a torque (the body map's torque_feedforward): they stand on their standing pose in
free-root physics, where bare position servos sag and tip over; with the commanded pose,
the CoM's tracking brings a pushed body back over its feet."""

import numpy as np
import pytest

from controller.retarget_stage import rest_frame
from retarget.robots import load_robot
from sim.physics import Physics
from sim.scene import build_scene
from sim.servo import Feedforward, Servos

FF_ROBOTS = ("humanoid", "g1", "h1")  # bare position servos tip these over on their stand


def on_its_stand(name: str):
    """(robot, its stand pose, a scene without actor, physics standing on that pose)."""
    robot = load_robot(name)
    rest = rest_frame(robot, "stand")
    scene = build_scene(robot, actor=False)
    p = Physics(scene.model, robot)
    p.set_joint_positions(rest.q)
    p.pin_root(rest.root_pos, rest.root_quat)
    p.forward()
    return robot, rest, scene, p


def stand(name: str, feedforward: bool, seconds: float = 3.0):
    """The robot's stand pose held, free root, 125 Hz commands x 4 steps; -> (tilt of the
    root [deg] at the end, the worst joint error [rad] over the last second, physics)."""
    robot, rest, scene, p = on_its_stand(name)
    servos = Servos(scene, p, free=True)
    if not feedforward:
        servos.ff = None
    worst = 0.0
    n = int(seconds * 125)
    for k in range(n):
        servos.command(rest.q)
        p.step(4)
        if k > n - 125:
            worst = max(worst, float(np.abs(p.joint_positions() - rest.q).max()))
    tilt = float(np.degrees(np.arccos(np.clip(p.root_up()[2], -1, 1))))
    return tilt, worst, p, servos


@pytest.mark.parametrize("name", FF_ROBOTS)
def test_bare_position_servos_sag_and_tip_the_robot_over(name):
    tilt, *_ = stand(name, feedforward=False)
    assert tilt > 30


@pytest.mark.parametrize("name", (*FF_ROBOTS, "t1"))
def test_with_the_feed_forward_it_stands_still_on_its_pose(name):
    tilt, worst, p, servos = stand(name, feedforward=True)
    assert tilt < 2 and worst < 0.02
    # only the joints' motors push: no force on any body, none on the root's six dofs,
    # and servo plus feed-forward within each actuator's force range
    d, m = p.data, p.model
    root = m.jnt_dofadr[m.body_jntadr[m.body(p.robot.body_map.root).id]]
    assert not d.xfrc_applied.any() and not d.qfrc_applied[root:root + 6].any()
    total = d.qfrc_applied[p.dofs] + d.actuator_force[p.actuators]
    lo, hi = m.actuator_forcerange[p.actuators].T
    limited = m.actuator_forcelimited[p.actuators] > 0
    assert np.all((total[limited] >= lo[limited] - 1e-6) & (total[limited] <= hi[limited] + 1e-6))
    assert np.abs(servos.ff.last).max() > 1


def test_the_body_maps_say_which_robots_take_a_torque():
    assert {n: load_robot(n).body_map.torque_feedforward for n in ("op3", "g1", "h1", "t1", "humanoid")} == {
        "op3": False, "g1": True, "h1": True, "t1": True, "humanoid": True}


def test_the_feed_forward_carries_the_weight_on_the_loaded_feet_and_nothing_in_the_air():
    robot, rest, scene, p = on_its_stand("humanoid")
    ff = Feedforward(scene, p)
    tau = ff.torques()
    # the legs carry the body: ankle and hip pitch torques are the big ones, a finger's
    # next to nothing; left and right alike on a symmetric stance
    legs = [robot.joint_index(j) for j in ("l_ankle_y", "r_ankle_y", "l_hip_y", "r_hip_y")]
    assert np.abs(tau[legs]).max() > 5 and np.abs(tau[robot.joint_index("l_index2")]) < 0.05
    assert tau[robot.joint_index("l_ankle_y")] == pytest.approx(tau[robot.joint_index("r_ankle_y")], rel=0.05)
    p.pin_root(rest.root_pos + (0, 0, 0.5), rest.root_quat)  # up in the air: nothing to stand on
    p.forward()
    assert not ff.torques().any()


def test_torque_off_relaxes_the_servos_and_drops_the_feed_forward():
    robot, rest, scene, p = on_its_stand("humanoid")
    servos = Servos(scene, p, free=True)
    servos.command(rest.q)
    assert p.data.qfrc_applied.any()
    servos.relax()
    assert not p.data.qfrc_applied.any()
    np.testing.assert_array_equal(p.controls(), p.joint_positions())


def test_pinned_or_without_the_setting_the_servos_get_the_commands_alone():
    for name, free in (("op3", True), ("op3", False), ("humanoid", False)):
        robot = load_robot(name)
        scene = build_scene(robot, actor=False)
        p = Physics(scene.model, robot)
        servos = Servos(scene, p, free)
        assert servos.ff is None
        q = np.full(robot.n_joints, 0.1)
        servos.command(q)
        np.testing.assert_array_equal(p.controls(), np.clip(q, *scene.model.actuator_ctrlrange[p.actuators].T))
        assert not p.data.qfrc_applied.any()


def test_a_foot_rocking_a_few_millimetres_up_still_carries_its_share():
    robot, rest, scene, p = on_its_stand("humanoid")
    ff = Feedforward(scene, p)
    both = ff.torques()
    assert ff.stance.on_floor() == [0, 1]
    for up, feet in ((0.005, [0, 1]), (0.05, [])):  # under SUPPORT_GAP, and well over it
        p.pin_root(rest.root_pos + (0, 0, up), rest.root_quat)
        p.forward()
        assert ff.stance.on_floor() == feet
    p.pin_root(rest.root_pos + (0, 0, 0.005), rest.root_quat)
    p.forward()
    # the weight's split does not jump onto one ankle as a heel leaves the floor
    np.testing.assert_allclose(ff.torques(), both, atol=0.05 * np.abs(both).max())


@pytest.mark.parametrize(("axis", "push"), [(0, 0.4), (1, 0.5)])
def test_the_com_tracking_brings_a_pushed_robot_back_over_its_feet(axis, push):
    """The humanoid on its stand pose, pushed (forward 0.4 m/s, sideways 0.5 m/s at the
    root): on the static torques alone it falls; tracking the commanded CoM it stands."""
    tilts = []
    for track in (False, True):
        robot, rest, scene, p = on_its_stand("humanoid")
        servos = Servos(scene, p, free=True)
        for k in range(375):
            if k == 60:
                p.data.qvel[p._root_v + axis] += push
            servos.command(rest.q, (rest.root_pos, rest.root_quat) if track else None, 1 / 125)
            p.step(4)
        tilts.append(float(np.degrees(np.arccos(np.clip(p.root_up()[2], -1, 1)))))
    assert tilts[0] > 45 and tilts[1] < 5, tilts


def test_the_com_tracking_asks_nothing_where_the_pose_is_the_commanded_one_wherever_it_stands():
    """Measured pose = commanded pose, at rest: no acceleration, whether the command puts
    the robot where it stands or 2 m away, turned by 90 degrees (the CoM is compared
    relative to the stance soles, in their heading). A commanded lean forward asks for an
    acceleration forward, within a_max."""
    import mujoco

    robot, rest, scene, p = on_its_stand("humanoid")
    ff = Feedforward(scene, p)
    on, com, vcom = ff.stance.on_floor(), p.data.subtree_com[ff.root].copy(), np.zeros(3)
    turn, quat = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]), np.zeros(4)  # 90 deg about z
    mujoco.mju_mulQuat(quat, turn, rest.root_quat)
    moved = (np.array([-rest.root_pos[1], rest.root_pos[0], rest.root_pos[2]]) + (2.0, -1.0, 0.0), quat)
    for root in ((rest.root_pos, rest.root_quat), moved):
        ff.tracking.reset()
        np.testing.assert_allclose(ff.tracking.acceleration(rest.q, root, 0.0, on, com, vcom), 0, atol=1e-6)
    lean = rest.q.copy()
    for j in ("l_ankle_y", "r_ankle_y"):  # the shins tipped forward over the feet
        lean[robot.joint_index(j)] += 0.1
    ff.tracking.reset()
    a = ff.tracking.acceleration(lean, (rest.root_pos, rest.root_quat), 0.0, on, com, vcom)
    assert 0 < np.linalg.norm(a) <= ff.tracking.a_max + 1e-9
    heading = p.data.xmat[ff.stance.bodies[0]].reshape(3, 3)[:2, 0]
    assert a @ heading > 0.9 * np.linalg.norm(a)
