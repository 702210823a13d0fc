"""The retargeter on both robots: scaling, IK, fingers, fallback, limits, bad input."""

import mink
import mujoco
import numpy as np
import pytest
from _retarget_poses import STAND, arms_down, fist, motion, reach, squat, tpose
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from marrs.kinematics import forward_kinematics
from marrs.skeleton import JOINT_INDEX
from retarget.errors import RetargetError
from retarget.filtering import OneEuroFilter
from retarget.frames import positions_to_human, positions_to_mujoco, rotations_to_mujoco
from retarget.ik import IKConfig
from retarget.quality import evaluate, frame_positions, jitter
from retarget.retargeter import RetargetConfig, Retargeter
from retarget.robots import load_robot
from retarget.validate import BadPose

ROBOTS = ("op3", "g1", "h1", "t1", "humanoid")
# Held-pose keypoint error bounds (/ height): the OP3's and T1's 3-DoF arms cannot copy
# every human arm exactly.
KEYPOINT_BOUND = {"op3": 0.03, "t1": 0.025, "g1": 0.008, "h1": 0.008, "humanoid": 0.005}


def standing_root_height(robot):
    """The root's height with the soles on the floor, in the calibration pose."""
    from retarget.scaling import _sole_height, frame_poses_at_calibration

    return robot.q_calibration[2] - _sole_height(robot, frame_poses_at_calibration(robot)[2])


@pytest.fixture(scope="module")
def robots():
    return {name: load_robot(name) for name in ROBOTS}


def hold(pose, frames=20):
    return np.repeat(pose[None], frames, axis=0)


def test_frame_conversion_is_the_cyclic_permutation():
    forward_h, left_h, up_h = np.eye(3)[2], np.eye(3)[0], np.eye(3)[1]
    assert np.allclose(positions_to_mujoco(forward_h), [1, 0, 0])
    assert np.allclose(positions_to_mujoco(left_h), [0, 1, 0])
    assert np.allclose(positions_to_mujoco(up_h), [0, 0, 1])
    p = np.random.default_rng(0).normal(size=(4, 3))
    assert np.allclose(positions_to_human(positions_to_mujoco(p)), p)
    # A rotation maps so that it commutes with the point map.
    r = forward_kinematics(squat(0.4)).rotations[JOINT_INDEX["left_knee"]]
    assert np.allclose(rotations_to_mujoco(r) @ positions_to_mujoco(p[0]),
                       positions_to_mujoco(r @ p[0]))


@pytest.mark.parametrize("name", ROBOTS)
def test_tpose_maps_to_the_calibration_pose_standing(name, robots):
    robot = robots[name]
    out = Retargeter(robot).step(tpose())
    # the posture task (towards qpos0) pulls a little where the T-pose is not qpos0
    assert np.abs(out.q - robot.q_calibration[robot.qpos_index]).max() < 0.03
    assert out.root_pos[2] == pytest.approx(standing_root_height(robot), abs=0.005)


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("pose", [arms_down, squat, reach])
def test_keypoints_follow_the_scaled_human(name, pose, robots):
    robot = robots[name]
    traj = Retargeter(robot, RetargetConfig(filter=None)).run(hold(pose()))
    quality = evaluate(robot, traj)
    assert quality.limit_violations == 0
    # Held poses converge; the OP3's 3-DoF arms cannot copy every human arm exactly.
    assert quality.keypoint_error < KEYPOINT_BOUND[name]


def test_humanoid_reach_puts_the_hand_at_the_scaled_wrist(robots):
    robot = robots["humanoid"]
    traj = Retargeter(robot).run(hold(reach()))
    frames = [f.frame for f in robot.body_map.frames]
    i = frames.index("r_hand")
    pos = frame_positions(robot, traj.qpos(robot))[-1, i]
    assert np.linalg.norm(pos - traj.targets[-1, i]) < 0.01
    assert pos[0] > 0.4  # in front of the body


def test_fingers_curl_with_the_human_fingers(robots):
    robot = robots["humanoid"]
    rt = Retargeter(robot)
    open_q = rt.step(arms_down()).q
    rt.reset()
    fist_q = rt.step(fist(1.0)).q
    for j in ("l_index1", "l_index2", "l_fingers1", "l_fingers2", "r_fingers2", "l_thumb_y"):
        i = robot.joint_index(j)
        assert open_q[i] == pytest.approx(0, abs=1e-6)
        assert fist_q[i] > 0.4, j


@pytest.mark.parametrize("name", ["op3", "humanoid", "g1", "h1"])
def test_direct_fallback_lowers_the_arms(name, robots):
    """1.45 rad down from the T-pose about the shoulder roll axis (+x on op3 and humanoid
    whose roll turns about -x; the G1 and H1 start from their calibration's +-90 deg)."""
    robot = robots[name]
    out = Retargeter(robot, RetargetConfig(method="direct", filter=None)).step(arms_down())
    roll = {"op3": "l_sho_roll", "humanoid": "l_shoulder_roll", "g1": "left_shoulder_roll_joint",
            "h1": "left_shoulder_roll"}[name]
    i = robot.joint_index(roll)
    cal = robot.q_calibration[robot.qpos_index[i]]
    sign = 1.0 if name in ("op3", "humanoid") else -1.0
    # less the body map's arm abduction, turned out in full on an arm straight down
    # (here sin(1.45) of it; retarget/scaling.py)
    down = 1.45 - robot.body_map.arm_abduction * np.sin(1.45)
    assert out.q[i] == pytest.approx(cal + sign * down, abs=1e-6)
    assert out.root_pos[2] == pytest.approx(standing_root_height(robot), abs=0.005)


def test_warm_start_is_deterministic_and_reset_forgets(robots):
    clip = motion(20)
    rt = Retargeter(robots["op3"])
    a = rt.run(clip)
    b = rt.run(clip)
    assert np.array_equal(a.q, b.q)
    rt.reset()
    rt.step(clip[0])
    assert rt.frame == 1


def test_filter_lowers_jitter_of_noisy_input(robots):
    rng = np.random.default_rng(1)
    clip = hold(arms_down(), 40)
    clip[:, :22] += rng.normal(scale=0.03, size=clip[:, :22].shape)
    raw = Retargeter(robots["op3"], RetargetConfig(filter=None)).run(clip)
    smooth = Retargeter(robots["op3"]).run(clip)
    assert jitter(smooth.q, 30) < 0.5 * jitter(raw.q, 30)


def test_one_euro_filter_passes_constants_and_follows_steps():
    f = OneEuroFilter(1 / 30)
    assert np.allclose([f(np.ones(3)) for _ in range(5)][-1], 1)
    for _ in range(60):
        y = f(np.full(3, 2.0))
    assert np.allclose(y, 2.0, atol=1e-3)
    with pytest.raises(ValueError):
        OneEuroFilter(0.0)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1), name=st.sampled_from(ROBOTS),
       method=st.sampled_from(["ik", "direct"]), spread=st.floats(0.0, np.pi),
       offline=st.booleans())
def test_targets_never_leave_the_joint_limits(seed, name, method, spread, offline, robots):
    """Random, often anatomically absurd, poses: every output is inside the ranges,
    streamed (causal filter) or retargeted as a whole clip (offline smoother)."""
    rng = np.random.default_rng(seed)
    clip = hold(tpose(), 4)
    axes = rng.normal(size=(4, 55, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    clip[:, :55] = axes * rng.uniform(0, spread, size=(4, 55, 1))
    clip[:, 55] += rng.normal(scale=0.3, size=(4, 3))
    robot = robots[name]
    traj = Retargeter(robot, RetargetConfig(method=method)).run(clip, offline=offline)
    lo, hi = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    assert np.all(traj.q >= lo) and np.all(traj.q <= hi)


def test_nan_pose_is_rejected_naming_the_frame_and_joint(robots):
    clip = hold(tpose(), 5)
    clip[3, JOINT_INDEX["left_elbow"], 1] = np.nan
    rt = Retargeter(robots["op3"])
    with pytest.raises(BadPose, match=r"frame 3: left_elbow is not finite"):
        rt.run(clip)


@pytest.mark.parametrize("bad,match", [
    (lambda p: p.__setitem__((JOINT_INDEX["right_knee"],), (0, 9.0, 0)), "'right_knee'.*full turn"),
    (lambda p: p.__setitem__((55,), (0, -5.0, 0)), "below the ground"),
    (lambda p: p.__setitem__((55,), (1e4, 1.0, 0)), "from the origin"),
])
def test_impossible_pose_is_rejected_before_the_solver(bad, match, robots):
    pose = tpose()
    bad(pose)
    rt = Retargeter(robots["op3"])
    with pytest.raises(BadPose, match=match) as e:
        rt.step(pose)
    assert "frame 0" in str(e.value)
    assert isinstance(e.value, RetargetError)


def test_joint_positions_are_accepted_and_bad_bones_rejected(robots):
    rt = Retargeter(robots["humanoid"])
    pos = forward_kinematics(arms_down()).positions
    out = rt.step(pos)
    assert out.q[robots["humanoid"].joint_index("l_shoulder_roll")] > 1.0
    pos = pos.copy()
    pos[JOINT_INDEX["left_wrist"]] += (0.3, 0, 0)
    with pytest.raises(BadPose, match="frame 1: bone 'left_elbow' -> 'left_wrist'"):
        rt.step(pos)
    with pytest.raises(RetargetError, match="shape"):
        rt.step(np.zeros((10, 3)))


def test_standing_human_gives_the_robot_its_standing_height(robots):
    for name, robot in robots.items():
        out = Retargeter(robot).step(tpose())
        assert out.root_pos[2] == pytest.approx(standing_root_height(robot), abs=0.005), name
        assert STAND > out.root_pos[2] or robot.height >= 1.7


def test_frame_jacobian_matches_finite_differences(robots):
    """mink's frame Jacobian on the real OP3 model against central differences of qpos."""
    robot = robots["op3"]
    m = robot.model
    rng = np.random.default_rng(3)
    q = m.qpos0.copy()
    q[robot.qpos_index] = rng.uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1]) * 0.5
    cfg = mink.Configuration(m, q)
    # mink's frame Jacobian is the body twist (local axes): rotate it to the world.
    rot = cfg.data.site("l_hand_site").xmat.reshape(3, 3)
    jac = rot @ cfg.get_frame_jacobian("l_hand_site", "site")[:3]  # (3, nv)
    d = mujoco.MjData(m)
    eps = 1e-6
    for k, (qa, va) in enumerate(zip(robot.qpos_index, robot.dof_index, strict=True)):
        col = []
        for s in (1, -1):
            d.qpos[:] = q
            d.qpos[qa] += s * eps
            mujoco.mj_kinematics(m, d)
            col.append(d.site("l_hand_site").xpos.copy())
        fd = (col[0] - col[1]) / (2 * eps)
        assert np.allclose(jac[:, va], fd, atol=1e-6), robot.joint_names[k]


def test_ik_converges_on_the_real_model_from_a_random_start(robots):
    """From a random in-range start, the IK reaches a reachable target pose (FK of a
    random robot configuration)."""
    robot = robots["op3"]
    rng = np.random.default_rng(5)
    m = robot.model
    goal = m.qpos0.copy()
    goal[robot.qpos_index] = rng.uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1]) * 0.4
    targets = frame_positions(robot, goal[None])[0]
    d = mujoco.MjData(m)
    d.qpos[:] = goal
    mujoco.mj_kinematics(m, d)
    rots = np.array([(d.body(f.frame).xmat if f.type == "body" else d.site(f.frame).xmat)
                     .reshape(3, 3) for f in robot.body_map.frames])
    rt = Retargeter(robot, RetargetConfig(filter=None))
    rt.ik.set_targets(targets, rots)
    q = rt.ik.solve(1 / 30, first=True)
    for _ in range(20):
        q = rt.ik.solve(1 / 30)
    reached = frame_positions(robot, q[None])[0]
    assert np.abs(reached - targets).max() < 0.01


def hand_shape(shape: str) -> np.ndarray:
    """Arms down, both hands in one of the synthetic generator's named shapes."""
    from marrs.synth.hands import finger_rotations, shape_vector

    pose = arms_down()
    for side in ("left", "right"):
        for row, aa in finger_rotations(shape_vector(shape)[None], side).items():
            pose[row] = aa[0]
    return pose


@pytest.mark.parametrize("shape", ["fist", "open", "point", "v"])
def test_human_hand_shapes_show_on_the_humanoid_fingers(shape, robots):
    """The generator's fist, open palm, point and V (marrs/synth/hands.py: fingers flex
    about local z, -z on the left hand, +z on the right; the thumb folds about x)."""
    robot = robots["humanoid"]
    q = Retargeter(robot, RetargetConfig(filter=None)).step(hand_shape(shape)).q
    hi = robot.joint_limits[:, 1]
    for side in ("l", "r"):
        def closed(j, side=side):
            i = robot.joint_index(f"{side}_{j}")
            return q[i] / hi[i]  # 0 open .. 1 fully flexed
        index = min(closed("index1"), closed("index2"))
        others = min(closed("fingers1"), closed("fingers2"))
        thumb = closed("thumb_y")
        if shape == "fist":
            assert index > 0.8 and others > 0.8 and thumb > 0.5, side
        elif shape == "open":
            assert max(closed("index1"), closed("index2"), closed("fingers1"),
                       closed("fingers2"), thumb) < 0.05, side
        elif shape == "point":
            assert max(closed("index1"), closed("index2")) < 0.05 and others > 0.8, side
            assert thumb > 0.5, side
        else:  # V: index and middle straight; ring and little curled (grouped with middle)
            assert max(closed("index1"), closed("index2")) < 0.05, side
            assert 0.4 < others < 0.9, side


def test_subject_skeleton_keeps_a_tall_subject_on_the_floor(robots):
    """A 1.90 m subject standing: with their skeleton the robot stands at its own height;
    with the default 1.70 m one the pinned IK floats (it takes the person's height as it
    comes; the balanced IK grounds the person: the next test)."""
    from marrs.skeleton import Skeleton

    tall = Skeleton.default(1.90)
    pose = tpose()
    pose[55, 1] = tall.pelvis_standing_height()
    for name, robot in robots.items():
        own = Retargeter(robot, skeleton=tall).step(pose)
        assert own.root_pos[2] == pytest.approx(standing_root_height(robot), abs=0.005), name
        default = Retargeter(robot).step(pose)
        assert default.root_pos[2] > standing_root_height(robot) + 0.02 * robot.height, name


def test_the_balanced_ik_puts_a_tall_or_short_person_on_the_floor(robots):
    """On the default skeleton a 1.90 m subject's scaled person floats and a 1.50 m one's
    stands in the floor; while the IK balances, their lower foot is put on the floor."""
    from marrs.skeleton import Skeleton

    for height, sign in ((1.90, 1), (1.50, -1)):
        pose = tpose()
        pose[55, 1] = Skeleton.default(height).pelvis_standing_height()
        for name, robot in robots.items():
            for legs in ("follow", "stand"):
                rt = Retargeter(robot, RetargetConfig(ik=IKConfig(legs=legs)))
                feet = [(np.array(f.frames), f.rest_z) for f in rt.ik.balancer.feet]
                got = rt.step(pose)
                low = min(float((got.targets[fr, 2] - z).min()) for fr, z in feet)
                assert low == pytest.approx(0.0, abs=1e-9), (name, legs, height)
                assert sign * rt.ground > 0.02 * robot.height, (name, legs, height)
                raw = Retargeter(robot, RetargetConfig(ik=IKConfig(legs=legs), ground_speed=None))
                assert np.allclose(raw.step(pose).targets[:, 2] - rt.ground, got.targets[:, 2])


def test_the_ground_follows_the_persons_lower_foot_at_ground_speed_only(robots):
    """Causal grounding: the first frame's lower foot on the floor exactly; a jump of the
    person's whole body moves the ground at ground_speed at most, and it comes back."""
    robot = robots["g1"]
    base = tpose()
    rt = Retargeter(robot, RetargetConfig(ik=IKConfig(legs="follow"), ground_speed=0.05))
    first = rt.step(base)
    feet = [(np.array(f.frames), f.rest_z) for f in rt.ik.balancer.feet]

    def lower_foot(frame):
        return min(float((frame.targets[fr, 2] - z).min()) for fr, z in feet)
    assert lower_foot(first) == pytest.approx(0.0, abs=1e-9)
    up = base.copy()
    up[55, 1] += 0.10  # the whole person 10 cm up for 6 frames (a jump), then down
    per_frame = 0.05 * robot.height / 30
    grounds = [rt.ground]
    for x in [up] * 6 + [base] * 40:
        rt.step(x)
        grounds.append(rt.ground)
    steps = np.abs(np.diff(grounds))
    assert steps.max() <= per_frame + 1e-12 and max(grounds) > 0  # it moved, slowly
    assert max(grounds) <= 6 * per_frame + 1e-12  # six frames up: six steps at most
    assert grounds[-1] == pytest.approx(grounds[0], abs=1e-9)  # and came back


def test_a_bad_ground_speed_is_refused_and_the_pinned_ik_is_not_grounded(robots):
    for bad in (-1.0, float("nan")):
        with pytest.raises(RetargetError, match="ground_speed must be >= 0 .* got"):
            Retargeter(robots["op3"], RetargetConfig(ground_speed=bad))
    pose = tpose()
    pose[55, 1] += 0.3  # the person 30 cm up: the pinned IK's root goes with them
    a = Retargeter(robots["op3"], RetargetConfig(ground_speed=0.05)).step(pose)
    b = Retargeter(robots["op3"], RetargetConfig(ground_speed=None)).step(pose)
    assert np.array_equal(a.targets, b.targets)


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("yaw", [np.pi - 0.1, 2.5])
def test_first_frame_facing_away_converges_without_contortion(name, yaw, robots):
    """A reactor facing the actor (turned about half round) on the first frame: the root
    starts at its target, so the arm reaches as the human's does instead of the body
    turning through the joints and settling twisted (humanoid: 0.05 before)."""
    robot = robots[name]
    pose = reach()
    pose[0] = (0, yaw, 0)
    traj = Retargeter(robot, RetargetConfig(filter=None)).run(pose[None])
    assert evaluate(robot, traj).keypoint_error < KEYPOINT_BOUND[name]


def test_second_order_filter_removes_more_noise_than_the_first_order():
    from retarget.filtering import OneEuroConfig

    rng = np.random.default_rng(0)
    x = np.sin(np.linspace(0, 6, 300))[:, None] + rng.normal(scale=0.05, size=(300, 1))
    out = {}
    for order in (1, 2):
        f = OneEuroFilter(1 / 30, OneEuroConfig(min_cutoff=3.0, beta=0.0, order=order))
        out[order] = np.array([f(v) for v in x])
    assert jitter(out[2], 30) < 0.6 * jitter(out[1], 30)
    with pytest.raises(ValueError, match="order"):
        OneEuroFilter(1 / 30, OneEuroConfig(order=0))
