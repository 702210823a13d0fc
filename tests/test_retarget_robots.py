"""Robot descriptions: loading, the servo table, and bad descriptions failing at load."""

import json
import shutil

import mujoco
import numpy as np
import pytest

from retarget.errors import RetargetError
from retarget.robots import known_robots, load_robot

OP3_IDS = {
    1: "r_sho_pitch", 2: "l_sho_pitch", 3: "r_sho_roll", 4: "l_sho_roll", 5: "r_el", 6: "l_el",
    7: "r_hip_yaw", 8: "l_hip_yaw", 9: "r_hip_roll", 10: "l_hip_roll", 11: "r_hip_pitch",
    12: "l_hip_pitch", 13: "r_knee", 14: "l_knee", 15: "r_ank_pitch", 16: "l_ank_pitch",
    17: "r_ank_roll", 18: "l_ank_roll", 19: "head_pan", 20: "head_tilt",
}


def test_op3_loads_with_its_servo_table():
    robot = load_robot("op3")
    assert robot.n_joints == 20
    assert robot.joint_names == tuple(OP3_IDS[i] for i in range(1, 21))
    assert robot.joint_limits.shape == (20, 2)
    assert np.all(robot.joint_limits[:, 0] < robot.joint_limits[:, 1])
    assert {s.id: s.joint for s in robot.servos} == OP3_IDS
    assert all(s.model == "XM430-W350" and s.direction in (1, -1) for s in robot.servos)
    m = robot.model
    assert m.opt.timestep == pytest.approx(0.002)
    assert np.allclose(m.actuator_gainprm[:, 0], 21.1)
    assert np.allclose(m.actuator_forcerange, [[-5, 5]] * 20)
    assert 3.0 < m.body_mass.sum() < 3.3


def test_op3_zero_pose_has_no_self_contact():
    robot = load_robot("op3")
    d = mujoco.MjData(robot.model)
    mujoco.mj_forward(robot.model, d)
    assert d.ncon == 0


@pytest.mark.parametrize("name", known_robots())
def test_every_robot_limits_match_its_mjcf(name):
    robot = load_robot(name)
    m = robot.model
    assert np.array_equal(robot.joint_limits, m.jnt_range[robot.joint_ids])
    assert m.nu == robot.n_joints


def test_unknown_robot_lists_the_known_ones():
    with pytest.raises(RetargetError) as e:
        load_robot("nao")
    for name in known_robots():
        assert name in str(e.value)


@pytest.mark.parametrize(("frame", "field", "value", "match"), [
    (4, "frame", "l_wing_link", "l_wing_link"),  # a body the MJCF lacks
    (1, "human", "tail", "'tail'"),  # a joint SMPL-X lacks
])
def test_body_map_naming_a_missing_body_or_joint_fails_with_the_name(tmp_path, frame, field, value, match):
    folder = tmp_path / "op3"
    shutil.copytree(load_robot("op3").folder, folder)
    raw = json.loads((folder / "body_map.json").read_text())
    raw["frames"][frame][field] = value
    (folder / "body_map.json").write_text(json.dumps(raw))
    with pytest.raises(RetargetError, match=match):
        load_robot("op3", folder=folder)
