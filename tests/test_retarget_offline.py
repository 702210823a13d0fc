"""Offline (whole-clip) smoothing and self-collision avoidance, on the real robots with
real mink and MuJoCo."""

import mujoco
import numpy as np
import pytest
from _retarget_poses import arms_down, tpose

from marrs.skeleton import JOINT_INDEX
from retarget.errors import RetargetError
from retarget.ik import IKConfig
from retarget.quality import evaluate, jitter, keypoint_error
from retarget.retargeter import RetargetConfig, Retargeter
from retarget.robots import load_robot
from retarget.smoothing import SmootherConfig, smooth_trajectory

ROBOTS = ("op3", "humanoid")


@pytest.fixture(scope="module")
def robots():
    return {name: load_robot(name) for name in ROBOTS}


def elbow_bump(frames: int = 60, peak: int = 30) -> np.ndarray:
    """Arms down; the right elbow flexes and extends again (a smooth bump peaking at
    frame `peak`)."""
    t = np.arange(frames)
    clip = np.repeat(arms_down()[None], frames, axis=0)
    clip[:, JOINT_INDEX["right_elbow"], 1] = 1.2 * np.exp(-0.5 * ((t - peak) / 5.0) ** 2)
    return clip


def noisy(clip: np.ndarray, std: float = 0.02, seed: int = 0) -> np.ndarray:
    out = clip.copy()
    out[:, :22] += np.random.default_rng(seed).normal(scale=std, size=out[:, :22].shape)
    return out


@pytest.mark.parametrize("name", ROBOTS)
def test_offline_smoother_has_no_lag_where_the_causal_filter_has(name, robots):
    robot = robots[name]
    clip = elbow_bump()
    elbow = robot.joint_index("r_el" if name == "op3" else "r_elbow")
    raw = Retargeter(robot, RetargetConfig(filter=None)).run(clip)
    off = Retargeter(robot).run(clip, offline=True)
    causal = Retargeter(robot).run(clip)
    peak = int(np.argmax(np.abs(raw.q[:, elbow])))
    assert abs(int(np.argmax(np.abs(off.q[:, elbow]))) - peak) <= 1
    assert int(np.argmax(np.abs(causal.q[:, elbow]))) - peak >= 2


@pytest.mark.parametrize("name", ROBOTS)
def test_offline_smoother_halves_jitter_at_no_extra_error(name, robots):
    """Noisy input (0.02 rad on the body rotations): at least 2x less joint acceleration
    than per-frame IK, and no further from the clean motion's keypoints."""
    robot = robots[name]
    clean = elbow_bump(75, 35)
    clip = noisy(clean)
    raw = Retargeter(robot, RetargetConfig(filter=None)).run(clip)
    rt = Retargeter(robot)
    off = rt.run(clip, offline=True)
    assert jitter(off.q, 30) < 0.5 * jitter(raw.q, 30)
    truth = rt.scaled.targets(clean)[0]
    err_off = keypoint_error(robot, off._replace(targets=truth))[0]
    err_raw = keypoint_error(robot, raw._replace(targets=truth))[0]
    assert err_off <= 1.02 * err_raw
    assert evaluate(robot, off).limit_violations == 0


def test_offline_run_leaves_the_streaming_path_as_it_was(robots):
    """`run(offline=True)` restores the causal filter: step-by-step output afterwards is
    the same as from a fresh Retargeter."""
    robot = robots["op3"]
    clip = elbow_bump(20, 10)
    rt = Retargeter(robot)
    rt.run(clip, offline=True)
    assert rt.frame == 0
    a = np.array([rt.step(x).q for x in clip])
    fresh = Retargeter(robot)
    b = np.array([fresh.step(x).q for x in clip])
    assert np.array_equal(a, b)


def test_smoother_clips_to_the_joint_ranges_and_keeps_short_clips(robots):
    robot = robots["humanoid"]
    traj = Retargeter(robot, RetargetConfig(filter=None)).run(np.repeat(tpose()[None], 8, 0))
    lo, hi = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    bad = traj._replace(q=np.where(np.arange(8)[:, None] % 2, hi + 0.5, lo - 0.5))
    out = smooth_trajectory(robot, bad, SmootherConfig(weight=5.0))
    assert np.all(out.q >= lo) and np.all(out.q <= hi)
    two = smooth_trajectory(robot, bad._replace(q=bad.q[:2], root_pos=bad.root_pos[:2],
                                                root_quat=bad.root_quat[:2],
                                                targets=bad.targets[:2]))
    assert np.all(two.q >= lo) and np.all(two.q <= hi) and len(two.q) == 2


def test_bad_smoother_settings_are_rejected_by_name(robots):
    with pytest.raises(RetargetError, match="smoother must be"):
        Retargeter(robots["op3"], RetargetConfig(smoother="gaussian"))
    traj = Retargeter(robots["op3"]).run(elbow_bump(5, 2))
    with pytest.raises(RetargetError, match="anchor > 0"):
        smooth_trajectory(robots["op3"], traj, SmootherConfig(anchor=0.0))


def arm_into_the_hip() -> np.ndarray:
    """Left arm hanging and pressed inwards, across the hip: on the humanoid, the
    scaled targets put the forearm and the hand inside the pelvis and thigh."""
    pose = arms_down()
    pose[JOINT_INDEX["left_shoulder"]] = (0.0, 0.0, -1.75)
    pose[JOINT_INDEX["left_elbow"]] = (0.0, -0.6, 0.0)
    return pose


def min_gap(robot, qpos: np.ndarray, pairs) -> float:
    m = robot.model
    d = mujoco.MjData(m)
    ft = np.zeros(6)
    worst = np.inf
    for q in qpos:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for g1, g2 in pairs:
            worst = min(worst, mujoco.mj_geomDistance(m, d, g1, g2, 0.1, ft))
    return worst


def test_humanoid_collision_avoidance_keeps_the_arm_off_the_body(robots):
    """The same motion with and without self-collision avoidance: without it the IK puts
    the arm into the body (negative distance); with it (the humanoid's default) every
    commanded frame keeps a gap, causal or offline, and the limits hold."""
    robot = robots["humanoid"]
    frames = 40
    a = np.linspace(0, 1, frames)[:, None, None]
    clip = (1 - a) * arms_down()[None] + a * arm_into_the_hip()[None]
    avoid = Retargeter(robot)
    assert avoid.ik.collision_limit is not None  # on by default for the humanoid
    pairs = avoid.ik.collision_limit.geom_id_pairs
    free = Retargeter(robot, RetargetConfig(ik=IKConfig(collision_avoidance=False)))
    assert free.ik.collision_limit is None
    assert min_gap(robot, free.run(clip).qpos(robot), pairs) < 0
    for offline in (False, True):
        traj = avoid.run(clip, offline=offline)
        assert min_gap(robot, traj.qpos(robot), pairs) > 0.01, offline  # the gap is 2 cm
        assert evaluate(robot, traj).limit_violations == 0


def test_op3_keeps_collision_avoidance_off_by_default(robots):
    assert Retargeter(robots["op3"]).ik.collision_limit is None
    on = Retargeter(robots["op3"], RetargetConfig(ik=IKConfig(collision_avoidance=True)))
    assert on.ik.collision_limit is not None
