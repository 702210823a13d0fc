"""The simulation: standing, modes, the command-rate check, metrics, the wrapper."""

import numpy as np
import pytest
from _retarget_poses import arms_down, motion, tpose

from retarget.retargeter import RetargetConfig, Retargeter, Trajectory
from retarget.robots import load_robot
from sim.errors import SimError
from sim.physics import Physics
from sim.scene import build_scene
from sim.simulate import SimConfig, resample, simulate, substeps


@pytest.fixture(scope="module")
def op3():
    return load_robot("op3")


def standing(robot):
    """qpos0's root, lowered onto the floor (the Menagerie OP3's qpos0 floats 2 cm up)."""
    from retarget.scaling import _sole_height, frame_poses_at_calibration

    p = robot.model.qpos0[:3].copy()
    p[2] -= _sole_height(robot, frame_poses_at_calibration(robot)[2])
    return p


def held(robot, seconds, fps=30.0):
    """The robot's default targets (zero pose) at its standing root pose."""
    T = int(seconds * fps) + 1
    q0 = robot.model.qpos0
    return Trajectory(q=np.zeros((T, robot.n_joints)), root_pos=np.tile(standing(robot), (T, 1)),
                      root_quat=np.tile(q0[3:7], (T, 1)), targets=np.zeros((T, 0, 3)), fps=fps)


def test_op3_stands_5_s_free_base_on_default_targets(op3):
    scene = build_scene(op3, actor=False)
    res = simulate(scene, held(op3, 5.0), config=SimConfig(mode="free"))
    m = res.metrics
    assert m.duration == pytest.approx(5.0, abs=0.01)
    assert not m.fell
    z = res.qpos[:, 2]
    assert z.min() > 0.95 * standing(op3)[2]
    assert m.foot_slide < 0.01


def test_free_mode_detects_a_fall(op3):
    scene = build_scene(op3, actor=False)
    traj = held(op3, 2.0)
    traj.root_quat[:] = (np.cos(0.45), 0, np.sin(0.45), 0)  # start tipped 52 deg forward
    traj.root_pos[:, 2] += 0.05
    res = simulate(scene, traj, config=SimConfig(mode="free"))
    assert res.metrics.fell and res.metrics.fall_time < 2.0


def test_pinned_mode_tracks_a_retargeted_motion(op3):
    traj = Retargeter(op3).run(motion(45))
    scene = build_scene(op3)
    res = simulate(scene, traj, config=SimConfig(mode="pinned"))
    assert res.metrics.tracking_rms < 0.05
    # The Menagerie OP3's foot plates (7.8 cm wide, 1.7 cm apart at zero) brush in the
    # squat-and-turn (16 of 184 ticks); no other part touches another.
    assert all(p.startswith("l_ank_roll_link") and "|r_ank_roll_link" in p
               for p in res.metrics.self_collision_pairs), res.metrics.self_collision_pairs
    assert res.metrics.self_collision_ticks < 0.15 * res.metrics.ticks
    assert not res.metrics.fell
    # The root follows the retargeted root exactly.
    assert np.allclose(res.qpos[:, :3], traj.root_pos, atol=2e-3)


def test_command_rate_must_divide_the_physics_rate():
    assert substeps(0.002, 1 / 125) == 4
    assert substeps(0.002, 1 / 50) == 10
    with pytest.raises(SimError, match="not a whole multiple"):
        substeps(0.002, 1 / 30)


def test_simulation_runs_at_500_hz_and_rejects_bad_rates(op3):
    assert op3.model.opt.timestep == pytest.approx(0.002)
    scene = build_scene(op3, actor=False)
    with pytest.raises(SimError, match="whole multiple"):
        simulate(scene, held(op3, 0.2), config=SimConfig(control_hz=30.0))
    with pytest.raises(SimError, match="modes are: pinned, free"):
        simulate(scene, held(op3, 0.2), config=SimConfig(mode="floating"))


def test_resample_interpolates_between_frames(op3):
    traj = held(op3, 1.0)
    traj.q[:, 0] = np.linspace(0, 1, len(traj.q))
    q, _, quat = resample(traj, 125.0)
    assert len(q) == 126
    assert np.allclose(q[:, 0], np.linspace(0, 1, 126))
    assert np.allclose(np.linalg.norm(quat, axis=1), 1)


def test_self_collision_is_counted(op3):
    # Both forearms swung into the torso.
    traj = held(op3, 0.5)
    for j, v in (("l_sho_roll", 1.6), ("l_el", -2.0), ("r_sho_roll", -1.6), ("r_el", 2.0)):
        traj.q[:, op3.joint_index(j)] = v
    res = simulate(build_scene(op3, actor=False), traj, config=SimConfig(mode="pinned"))
    assert res.metrics.self_collision_ticks > 0
    assert res.metrics.self_collision_pairs


def test_physics_accessors_return_copies(op3):
    scene = build_scene(op3, actor=False)
    p = Physics(scene.model, op3)
    q = p.joint_positions()
    q[:] = 1.0
    assert np.all(p.joint_positions() == 0.0)
    pos, quat = p.root_pose()
    pos[:] = 9.0
    assert p.root_pose()[0][2] < 1.0
    p.set_controls(np.full(op3.n_joints, 0.1))
    assert np.allclose(p.controls(), 0.1)


def test_humanoid_scene_holds_the_actor_as_mocap_bodies():
    robot = load_robot("humanoid")
    scene = build_scene(robot)
    assert scene.model.nmocap == len(scene.actor_bones) + 1
    rt = Retargeter(robot, RetargetConfig(filter=None))
    traj = rt.run(np.stack([tpose(), arms_down(), arms_down()]))
    res = simulate(scene, traj, config=SimConfig(mode="pinned"))
    assert res.metrics.ticks == 9
