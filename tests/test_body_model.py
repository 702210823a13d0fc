"""The SMPL-X topology, units, rest skeleton and forward kinematics against hand-computed poses."""

import numpy as np
import pytest

from marrs.kinematics import forward_kinematics
from marrs.skeleton import (
    HAND_JOINTS,
    JOINT_INDEX,
    JOINT_NAMES,
    N_JOINTS,
    PARENTS,
    UNITS,
    Skeleton,
    joint,
)
from retarget.frames import positions_to_mujoco

J = JOINT_INDEX


def test_topology():
    assert len(JOINT_NAMES) == N_JOINTS == len(PARENTS) == 55
    assert PARENTS[0] == -1 and all(0 <= p < j for j, p in enumerate(PARENTS) if j > 0)
    assert PARENTS[J["left_wrist"]] == J["left_elbow"]
    assert all(PARENTS[J[f"left_{f}1"]] == J["left_wrist"] for f in ("index", "thumb"))
    assert PARENTS[J["jaw"]] == J["head"]


def test_units_partition_the_rows():
    body, hands = set(UNITS["body"]), set(UNITS["hands"])
    assert len(hands) == 30 and hands == set(HAND_JOINTS)
    assert body | hands == set(range(56)) and not body & hands
    assert 55 in body  # the translation row belongs to the body unit


def test_unknown_joint_lists_valid_names():
    with pytest.raises(KeyError, match="joints are: pelvis"):
        joint("left_tail")


def test_rest_skeleton_scales_with_height():
    s = Skeleton.default()
    assert s.height == pytest.approx(1.70, abs=1e-6)
    assert Skeleton.default(1.87).height == pytest.approx(1.87, abs=1e-6)
    long_legs = Skeleton.default(1.7, {"legs": 1.1})
    assert long_legs.pelvis_standing_height() > s.pelvis_standing_height()
    with pytest.raises(ValueError, match="groups are"):
        Skeleton.default(1.7, {"tail": 1.0})
    with pytest.raises(ValueError, match="outside"):
        Skeleton.default(float("nan"))


def test_zero_pose_is_the_rest_pose_at_the_translation():
    s = Skeleton.default()
    pose = np.zeros((56, 3))
    pose[55] = [0.5, 0.96, -1.0]
    fk = forward_kinematics(pose, s)
    np.testing.assert_allclose(fk.positions, s.rest_positions() + pose[55], atol=1e-12)
    np.testing.assert_allclose(fk.rotations, np.broadcast_to(np.eye(3), (55, 3, 3)), atol=1e-12)


def test_root_yaw_turns_the_body():
    s = Skeleton.default()
    pose = np.zeros((56, 3))
    pose[0] = [0.0, np.pi / 2, 0.0]  # +90 deg about y: the left (+x) turns to -z
    p = forward_kinematics(pose, s).positions
    rest = s.rest_positions()
    np.testing.assert_allclose(p[J["left_hip"]], [0.0, rest[J["left_hip"], 1], -rest[J["left_hip"], 0]], atol=1e-12)


def test_elbow_bend_by_hand():
    s = Skeleton.default()
    pose = np.zeros((56, 3))
    # Left elbow flexes 90 deg about -y: the forearm (+x in the T-pose) turns to +z.
    pose[J["left_elbow"]] = [0.0, -np.pi / 2, 0.0]
    p = forward_kinematics(pose, s).positions
    elbow = p[J["left_elbow"]]
    forearm = np.linalg.norm(s.offsets[J["left_wrist"]])
    np.testing.assert_allclose(p[J["left_wrist"]], elbow + [0.0, 0.0, forearm], atol=1e-12)
    # Shoulder down 90 deg about z (arm hangs): the elbow is below the shoulder.
    pose[:] = 0
    pose[J["left_shoulder"]] = [0.0, 0.0, -np.pi / 2]
    p = forward_kinematics(pose, s).positions
    upper = np.linalg.norm(s.offsets[J["left_elbow"]])
    np.testing.assert_allclose(p[J["left_elbow"]], p[J["left_shoulder"]] + [0.0, -upper, 0.0], atol=1e-12)


def test_fk_batches_and_rejects_bad_shapes():
    pose = np.random.default_rng(0).normal(size=(2, 7, 56, 3)) * 0.3
    fk = forward_kinematics(pose)
    assert fk.positions.shape == (2, 7, 55, 3) and fk.rotations.shape == (2, 7, 55, 3, 3)
    single = forward_kinematics(pose[1, 3])
    np.testing.assert_allclose(fk.positions[1, 3], single.positions)
    with pytest.raises(ValueError, match=r"\(\.\.\., 56, 3\)"):
        forward_kinematics(np.zeros((10, 55, 3)))


def test_y_up_to_z_up_keeps_handedness():
    m = positions_to_mujoco(np.eye(3))
    assert np.isclose(np.linalg.det(m), 1.0)
    np.testing.assert_allclose(positions_to_mujoco(np.array([0.0, 0.0, 1.0])), [1.0, 0.0, 0.0])  # forward
    np.testing.assert_allclose(positions_to_mujoco(np.array([0.0, 1.0, 0.0])), [0.0, 0.0, 1.0])  # up
